"""Benchmark: truth simulation of one 14.65 ms e-jet ejection at 100 ns RK4 steps
(146 500 steps), compiled, with the same step in CasADi's virtual machine as the baseline of
the same run (bench/bench_truth.py also times the former graph). Prints one JSON object."""

import json
import time

import numpy as np

from sim_plants.ejet.params import EjetParams
from sim_plants.ejet.setup import EjetSetup, nominal_pulse
from sim_plants.ejet.truth import TruthSimulator


def main(repeats: int = 5) -> dict:
    params = EjetParams.from_file()
    n = EjetSetup().n_samples
    t0 = time.perf_counter()
    sim = TruthSimulator(params, n)
    build = time.perf_counter() - t0
    V2 = nominal_pulse(params, n) + params.V_l**2
    times, vm_times, vm = [], [], TruthSimulator(params, n, backend="vm")
    for _ in range(repeats):
        t0 = time.perf_counter()
        traj = sim.simulate(V2)
        times.append(time.perf_counter() - t0)
    for _ in range(3):
        t0 = time.perf_counter()
        vm.simulate(V2)
        vm_times.append(time.perf_counter() - t0)
    steps = (n - 1) * sim.substeps
    return {"benchmark": "ejet_truth_trial", "duration_s": (n - 1) * sim.sample_time, "rk4_step_s": sim.rk4_step,
            "rk4_steps": steps, "backend": sim.stepper.backend, "build_seconds": build,
            "trial_seconds_median": float(np.median(times)), "trial_seconds_min": float(np.min(times)),
            "steps_per_second": steps / float(np.median(times)), "vm_trial_seconds_median": float(np.median(vm_times)),
            "target_seconds": 0.05, "deposited_volume_pL": traj.deposited_volume * 1e15}


if __name__ == "__main__":
    print(json.dumps(main()))
