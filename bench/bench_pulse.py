"""Speed and certified bounds of robust pulse design (issues 5 and 12): prints one JSON object.

* design.<method>: one design (no cache) for the khalate2012 preset with the order-8 surrogate reference
  (n = 12): end-to-end seconds, the synthesis solver's and the certificate's seconds, the certified bound of
  the returned 800 samples (gamma_upper; Lemma 1: nominal_bound; FIR: none, grid_worst_case), the synthesis
  bound and the analysis bound of the untruncated filter, grid worst case, nominal cost against the
  realisation and against the samples, solver status and which solver answered
* theorem1_refusal: robust-common on the printed polytope (not quadratically stable): seconds of the answer
  in process (designer loaded, as in the pulse server) and in a new `ilc pulse design` process, the rate
* half.<method>: robust-common and robust-pdlf on the half-size polytope (vertices Delta_i / 2, quadratically
  stable), where Theorem 1 is feasible: the same figures (--no-half skips them: Theorem 2 takes ~40 s there)
* grid_eval_s:  worst-case evaluation of one rational filter on the 101 x 101 masked grid (6831 models),
  filter Gramians (generator_costs) plus the exact cost of its 800-sample waveform (waveform_costs)
* cache_hit_ms: median of 20 identical cached requests (in-process; a new process adds the imports)
* sweep_s:      DoD sweep, 3 pulses x 5 channel models x 36 frequencies x 12 drops; with its spreads
Usage: python bench/bench_pulse.py [--methods nominal,robust-pdlf,robust-common,fir] [--no-half]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import tempfile
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]


def design(method: str, **fields) -> tuple[dict, dict]:
    """End-to-end design (validation, ERA, model, SDP, certificate, grid costs) without the cache."""
    from ilc_core.pulse.design import DesignError, run_design
    from ilc_core.pulse.request import PulseRequest

    t0 = time.perf_counter()
    try:
        r = run_design(PulseRequest(method=method, plant_preset="khalate2012", **fields).validate())
    except DesignError as exc:
        return {}, {"seconds": time.perf_counter() - t0, "success": False, "message": str(exc)}
    wall = time.perf_counter() - t0
    cert, d = r["certificate"], r["details"]
    row = {"seconds": wall, "solver_seconds": r["solve_seconds"] - d.get("analysis_seconds", 0.0),
           "certificate_seconds": d.get("analysis_seconds"), "gamma_upper": r["gamma_upper"],
           "nominal_bound": r["nominal_bound"], "synthesis_bound": cert.get("synthesis_bound"),
           "filter_bound": cert.get("filter_bound"), "grid_worst_case": r["grid_worst_case"],
           "nominal_cost": r["nominal_cost"], "nominal_cost_samples": r["nominal_cost_samples"],
           "status": r["solver_status"], "solver": d["solver"], "analysis_solver": d.get("analysis_solver"),
           "max_abs_u": float(np.max(np.abs(r["waveform"])))}
    return r, row


def theorem1_refusal() -> dict:
    """robust-common on the printed polytope: in process after the designer is loaded, and in a new process."""
    from ilc_core.pulse.request import PulseRequest, design_pulse
    from ilc_nodes.pulse_server_node import _load_designer

    _load_designer()
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        r = design_pulse(PulseRequest(method="robust-common", plant_preset="khalate2012"), cache=False)
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    out = subprocess.run([str(REPO / "ilc"), "pulse", "design", "--method", "robust-common", "--no-cache", "--json"],
                         capture_output=True, text=True, timeout=120)
    process = time.perf_counter() - t0
    qs = r["certificate"]["quadratic_stability"]
    return {"in_process_s": float(np.median(times)), "new_process_s": process, "success": r["success"],
            "cli_exit_code": out.returncode, "contraction_rate": qs["contraction_rate"],
            "dual_margin": qs["dual_margin"], "message": r["message"]}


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
    parser.add_argument("--no-half", action="store_true", help="skip the half-size polytope designs")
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
    out["theorem1_refusal"] = theorem1_refusal()
    if not args.no_half:
        vnum, vden = channel.vertex_models(0.5 * channel.vertices())
        half = {"vertex_numerators": vnum.tolist(), "vertex_denominators": vden.tolist()}
        out["half"] = {m: design(m, **half)[1] for m in ("robust-common", "robust-pdlf")}
    pulses["trapezoid"] = trapezoid(channel.PARAMS["surrogate_reference"])
    out["grid_eval_s"] = grid_eval()
    out["cache_hit_ms"] = cache_hit_ms()
    out["sweep"] = sweep(pulses)
    out["cpu_count"] = os.cpu_count()
    out["load_average_1min"] = os.getloadavg()[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
