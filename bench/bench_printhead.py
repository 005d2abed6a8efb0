"""Speed of the printhead ILILC and gradient updates (issue 4 targets): prints one JSON object.

* per-trial update of the control-rate laws (5.81) at the default length (999 lifted samples)
  and at N = 100 000 (the surrogate reference tiled 100 times), with the peak traced memory;
* the dense path (explicit N x N inverse Jacobian, then a mat-vec) for growing N up to a
  memory cap, for comparison.

Update times are measured without tracemalloc; memory in one extra traced update.
Run: python bench/bench_printhead.py  (about a minute on one core).
"""

from __future__ import annotations

import json
import time
import tracemalloc

import numpy as np

from ilc_core.inversion.pwa import PWALiftedModel, PWAStableInverse
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from sim_plants.printhead.models import PARAMS, control_model
from sim_plants.printhead.rates import downsample
from sim_plants.printhead.setup import PrintheadSetup, q_filter

DENSE_MEMORY_CAP = 600e6  # [bytes] stop the dense sweep before this much traced memory


def control_reference(repeats: int) -> np.ndarray:
    r = downsample(PrintheadSetup().default_reference(), 2)
    return np.tile(r, repeats)


def time_updates(r: np.ndarray, trials: int = 5) -> dict:
    """Learn on the noisy control model for ``trials`` trials; time every update (new u, y each time)."""
    model = control_model(r)
    t0 = time.perf_counter()
    inverse, lifted = PWAStableInverse(model), PWALiftedModel(model)
    build = time.perf_counter() - t0
    out = {"n_lifted": r.size - 1, "build_s": build}
    for name, law in (("ililc", IlilcLaw(r, inverse, q_filter(), PARAMS["edge_mask"])),
                      ("gradient", GradientLaw(r, lifted, PARAMS["gradient_gain"], q_filter(), PARAMS["edge_mask"]))):
        rng = np.random.default_rng(0)
        u, times = law.initial_input(), []
        for _ in range(trials):
            y = np.r_[0.0, PWALiftedModel(model).value(u[:-1])] + 50e-6 * rng.standard_normal(r.size)
            t0 = time.perf_counter()
            u = law.update(u, y)
            times.append(time.perf_counter() - t0)
        y = np.r_[0.0, PWALiftedModel(model).value(u[:-1])] + 50e-6 * rng.standard_normal(r.size)
        snapshot = law.get_state()
        tracemalloc.start()                     # separate pass: tracemalloc slows numpy allocations
        law.update(u, y)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        law.set_state(snapshot)
        e = r - np.r_[0.0, PWALiftedModel(model).value(u[:-1])]
        out[name] = {"update_s_median": float(np.median(times)), "update_s_max": float(np.max(times)),
                     "peak_traced_bytes": int(peak), "bytes_per_sample": peak / r.size,
                     "final_nrmse_control_model": float(np.sqrt(np.mean(e**2)) / np.max(np.abs(r)))}
    return out


def dense_sweep() -> list:
    rows = []
    for repeats in (1, 2, 4):  # N = 999, 1999, 3999
        r = control_reference(repeats)
        model = control_model(r)
        inverse = PWAStableInverse(model)
        y = np.r_[0.0, PWALiftedModel(model).value(np.zeros(r.size - 1))][1:]
        e = r[1:] - y
        tracemalloc.start()
        t0 = time.perf_counter()
        step = inverse.jacobian(y) @ e
        elapsed = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        agree = float(np.linalg.norm(step - inverse.jvp(y, e)) / np.linalg.norm(step))
        rows.append({"n_lifted": r.size - 1, "dense_step_s": elapsed, "peak_traced_bytes": peak,
                     "jvp_relative_difference": agree})
        if 4 * peak > DENSE_MEMORY_CAP:   # the next size (double N) needs about 4x
            break
    return rows


def main() -> None:
    result = {"default": time_updates(control_reference(1)),
              "long": time_updates(control_reference(100), trials=3),
              "dense": dense_sweep(),
              "dense_memory_cap_bytes": DENSE_MEMORY_CAP}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
