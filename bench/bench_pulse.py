"""Speed figures of robust pulse design (issue 5): prints one JSON object.

* design.<method>: end-to-end seconds of one design (no cache) for the khalate2012 preset with the order-8
  surrogate reference (n = 12), the SDP solver's own seconds, the bounds, the solver status and which solver
  answered (IPM = ilc_core.pulse.ipm; CLARABEL when it fell back)
* grid_eval_s:  worst-case evaluation of one rational filter on the 101 x 101 masked grid (6831 models),
  filter Gramians (generator_costs) plus the exact cost of its 800-sample waveform (waveform_costs)
* cache_hit_ms: median of 20 identical cached requests (in-process; a new process adds the imports)
* sweep_s:      DoD sweep, 3 pulses x 5 channel models x 36 frequencies x 12 drops; with its spreads
Usage: python bench/bench_pulse.py [--methods nominal,robust-pdlf,robust-common,fir]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np


def design(method: str) -> tuple[dict, dict]:
    """End-to-end design (validation, ERA, model, SDP, grid verification) without the cache."""
    from ilc_core.pulse.design import run_design
    from ilc_core.pulse.request import PulseRequest

    t0 = time.perf_counter()
    r = run_design(PulseRequest(method=method, plant_preset="khalate2012").validate())
    wall = time.perf_counter() - t0
    return r, {"seconds": wall, "solver_seconds": r["solve_seconds"], "gamma_upper": r["gamma_upper"],
               "gamma_lower": r["gamma_lower"], "nominal_cost": r["nominal_cost"], "status": r["solver_status"],
               "solver": r["details"]["solver"],
               "max_abs_u": float(np.max(np.abs(r["waveform"])))}


def grid_eval() -> float:
    from ilc_core.pulse.design import filter_generator, reference_for, synthesise
    from ilc_core.pulse.grid import polytope_grid
    from ilc_core.pulse.h2 import generator_costs, waveform_costs
    from ilc_core.pulse.model import build_model
    from ilc_core.pulse.request import PulseRequest
    from ilc_core.pulse.waveform import truncate

    req = PulseRequest(method="nominal", plant_preset="khalate2012").validate()
    model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators,
                        reference_for(req))
    sol = synthesise("nominal", model)
    t0 = time.perf_counter()
    grid = polytope_grid(req.vertex_numerators, req.vertex_denominators, 101)
    A_g, B_g = model.plants(grid.coefficients[:, :5], grid.coefficients[:, 5:])
    generator_costs(filter_generator(model, sol), A_g, B_g, model.C_S)
    wave = truncate(sol.A, sol.B, sol.C, sol.D, 800)
    waveform_costs(wave.samples, (model.A_R, model.B_R, model.C_R), A_g, B_g, model.C_S)
    return time.perf_counter() - t0


def cache_hit_ms() -> float:
    from ilc_core.pulse.request import PulseRequest, design_pulse

    req = PulseRequest(method="fir", plant_preset="khalate2012")
    design_pulse(req)
    times = []
    for _ in range(20):
        t0 = time.perf_counter()
        design_pulse(req)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def sweep(pulses: dict) -> dict:
    from sim_plants.inkjet import channel, dod

    deltas = np.vstack([[0.0, 0.0], channel.vertices()])
    t0 = time.perf_counter()
    res = dod.compare(pulses, deltas, dod.default_frequencies(), eject=41)
    seconds = time.perf_counter() - t0
    return {"seconds": seconds, "worst_spread": {k: v["worst_spread"] for k, v in res.items()},
            "worst_relative_spread": {k: v["worst_relative_spread"] for k, v in res.items()},
            "nominal_model_spread": {k: v["models"][0]["spread"] for k, v in res.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="nominal,robust-pdlf,robust-common,fir")
    args = parser.parse_args()
    os.environ["ILC_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench-pulse-")
    from ilc_core.pulse.reference import trapezoid
    from sim_plants.inkjet import channel

    out, pulses = {"design": {}}, {}
    for method in args.methods.split(","):
        r, row = design(method)
        out["design"][method] = row
        if method in ("nominal", "robust-pdlf"):
            pulses[method] = np.asarray(r["waveform"])
    pulses["trapezoid"] = trapezoid(channel.PARAMS["surrogate_reference"])
    out["grid_eval_s"] = grid_eval()
    out["cache_hit_ms"] = cache_hit_ms()
    out["sweep"] = sweep(pulses)
    out["cpu_count"] = os.cpu_count()
    out["load_average_1min"] = os.getloadavg()[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
