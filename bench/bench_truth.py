"""Speed of the truth simulations (issue 15): prints one JSON object.

Every figure is the median of several runs, next to its baselines measured in the same run:
* printhead truth trial (N = 1999): compiled step loop, the same step in CasADi's virtual machine, the former
  pure-Python loop (the test oracle in tests/test_truth_speed_paths.py), and a scipy.signal.lfilter pass of a
  4th-order filter of the same length (the issue's yardstick, target <= 20x it and <= 1 ms);
* e-jet ejection (146 500 RK4 steps): compiled, virtual machine, the former mapaccum graph (target <= 50 ms);
* cart-pendulum and MSD trials: compiled against the former Python loops, and the estimated time of the
  Table 4.2 study (20 bins x 50 models x 50 trials, ILILC and gradient ILC) on 2 cores with the law updates;
* the one-off compile time of each step library with an empty cache (a temporary ILC_CACHE_DIR).
Wall-clock seconds (``*_s``); ``*_cpu_s`` is the process CPU time of the same call, which other jobs on shared
cores inflate less.
Run: python bench/bench_truth.py  (about a minute).
"""

from __future__ import annotations

import json
import os
import pathlib
import sys
import tempfile
import time

import numpy as np
from scipy.signal import butter, lfilter

from sim_plants.cart_pendulum import model as cp
from sim_plants.cart_pendulum.setup import NOMINAL as CP_NOMINAL
from sim_plants.cart_pendulum.setup import TS as CP_TS
from sim_plants.cart_pendulum.setup import CartPendulumSetup, G
from sim_plants.ejet import truth as ejet_truth
from sim_plants.ejet.params import EjetParams
from sim_plants.ejet.setup import EjetSetup, nominal_pulse
from sim_plants.msd import model as msd
from sim_plants.msd.setup import PARAMS as MSD_PARAMS
from sim_plants.msd.setup import MsdSetup
from sim_plants.printhead.models import TruthLoop, truth_step
from sim_plants.printhead.setup import PrintheadSetup
from sim_plants.stepper import StepLoop

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import test_truth_speed_paths as oracles  # noqa: E402  (the former implementations, kept only there)

CORES = 2
TABLE_4_2_MODELS, TABLE_4_2_TRIALS = 20 * 50, 50


def median_seconds(fn, repeats: int, clock=time.perf_counter) -> float:
    """Median over ``repeats`` calls of fn, wall-clock (default) or process CPU time (time.process_time)."""
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return float(np.median(times))


def printhead() -> dict:
    setup = PrintheadSetup()
    r = setup.default_reference()
    u = np.zeros(r.size)
    fast, vm = TruthLoop(backend="compiled"), TruthLoop(backend="vm")
    plant = setup.truth(r, seed=0)
    x = np.random.default_rng(0).standard_normal(r.size)
    b, a = butter(4, 0.1)
    out = {"n_samples": int(r.size),
           "compiled_s": median_seconds(lambda: fast.simulate(r, u, np.random.default_rng(1)), 200),
           "compiled_cpu_s": median_seconds(lambda: fast.simulate(r, u, np.random.default_rng(1)), 200,
                                            time.process_time),
           "run_trial_s": median_seconds(lambda: plant.run_trial(u), 200),
           "vm_s": median_seconds(lambda: vm.simulate(r, u, np.random.default_rng(1)), 20),
           "former_python_s": median_seconds(lambda: oracles.printhead_oracle(fast, r, u, np.random.default_rng(1)),
                                             10),
           "lfilter_4th_order_s": median_seconds(lambda: lfilter(b, a, x), 500)}
    out["compiled_over_lfilter"] = out["compiled_s"] / out["lfilter_4th_order_s"]
    out["run_trial_over_lfilter"] = out["run_trial_s"] / out["lfilter_4th_order_s"]
    out["speedup_over_former"] = out["former_python_s"] / out["compiled_s"]
    out["targets"] = {"seconds": 1e-3, "times_lfilter": 20}
    return out


def ejet() -> dict:
    p = EjetParams.from_file()
    n = EjetSetup().n_samples
    V2 = nominal_pulse(p, n) + p.V_l**2
    fast = ejet_truth.TruthSimulator(p, n, backend="compiled")
    vm = ejet_truth.TruthSimulator(p, n, backend="vm")
    out = {"rk4_steps": (n - 1) * fast.substeps,
           "compiled_s": median_seconds(lambda: fast.simulate(V2), 9),
           "compiled_cpu_s": median_seconds(lambda: fast.simulate(V2), 9, time.process_time),
           "vm_s": median_seconds(lambda: vm.simulate(V2), 3),
           "former_graph_s": median_seconds(lambda: oracles.ejet_oracle(fast, V2), 3)}
    out["ns_per_rk4_step"] = 1e9 * out["compiled_s"] / out["rk4_steps"]
    out["speedup_over_former"] = out["former_graph_s"] / out["compiled_s"]
    out["target_seconds"] = 0.05
    return out


def cart_pendulum() -> dict:
    setup = CartPendulumSetup()
    r = setup.default_reference()
    n = r.size
    plant = setup.truth(r, seed=0)
    zero, noise = np.zeros(n), 0.0315 * np.random.default_rng(0).standard_normal(n)
    out = {"n_samples": int(n),
           "run_trial_s": median_seconds(lambda: plant.run_trial(zero), 200),
           "former_python_s": median_seconds(
               lambda: oracles.cart_pendulum_oracle(CP_NOMINAL, r, zero, CP_TS, G, noise), 10)}
    laws = {}
    for name in ("ililc", "gradient"):
        t0 = time.perf_counter()
        law = setup.make_law(name, r)
        build = time.perf_counter() - t0
        u = law.initial_input()
        times = []
        for _ in range(5):
            y = plant.run_trial(u).output
            t0 = time.perf_counter()
            u = law.update(u, y)
            times.append(time.perf_counter() - t0)
        laws[name] = {"build_s": build, "update_s": float(np.median(times))}
    out["laws"] = laws
    per_model = sum(TABLE_4_2_TRIALS * (out["run_trial_s"] + law["update_s"]) + law["build_s"]
                    for law in laws.values())
    out["table_4_2_estimate_s"] = TABLE_4_2_MODELS * per_model / CORES
    out["table_4_2_truth_share"] = TABLE_4_2_MODELS * 2 * TABLE_4_2_TRIALS * out["run_trial_s"] / CORES \
        / out["table_4_2_estimate_s"]
    out["target_seconds"] = 15 * 60
    return out


def msd_trials() -> dict:
    setup = MsdSetup()
    r = setup.default_reference()
    u = np.zeros(r.size)
    rk4, euler = setup.truth(r, seed=0), setup.truth(r, seed=0, model_error=0.0)
    theta, h = rk4.theta, float(MSD_PARAMS["truth_sample_time"])
    sub = int(round(float(MSD_PARAMS["model_sample_time"]) / h))
    return {"n_samples": int(r.size), "rk4_substeps": sub,
            "rk4_run_trial_s": median_seconds(lambda: rk4.run_trial(u), 50),
            "rk4_former_python_s": median_seconds(lambda: oracles.msd_rk4_oracle(theta, u, sub, h), 3),
            "euler_run_trial_s": median_seconds(lambda: euler.run_trial(u), 200),
            "euler_former_python_s": median_seconds(
                lambda: oracles.msd_euler_oracle(euler.theta, u, float(MSD_PARAMS["model_sample_time"]), False), 10)}


def cold_compile() -> dict:
    """Seconds to generate and compile each step library into an empty cache."""
    steps = {"printhead": truth_step(5), "ejet": ejet_truth.step_function(1e-7),
             "cart_pendulum": cp.truth_step(CP_TS, G), "msd_rk4": msd.rk4_truth_step(1e-3)}
    old = os.environ.get("ILC_CACHE_DIR")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["ILC_CACHE_DIR"] = tmp
        try:
            for name, step in steps.items():
                t0 = time.perf_counter()
                StepLoop(step, "compiled")
                out[name] = time.perf_counter() - t0
        finally:
            if old is None:
                del os.environ["ILC_CACHE_DIR"]
            else:
                os.environ["ILC_CACHE_DIR"] = old
    return out


def main() -> None:
    print(json.dumps({"benchmark": "truth_simulations", "printhead": printhead(), "ejet": ejet(),
                      "cart_pendulum": cart_pendulum(), "msd": msd_trials(), "cold_compile_s": cold_compile()}))


if __name__ == "__main__":
    main()
