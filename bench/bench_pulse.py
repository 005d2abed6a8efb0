"""Speed and certified bounds of robust pulse design (issues 5 and 12): prints one JSON object.

* design.<method>: one design (no cache) for the khalate2012 preset with the order-8 surrogate reference
  (n = 12): end-to-end seconds, the synthesis solver's and the certificate's seconds, the certified bound of
  the returned 800 samples (gamma_upper; Lemma 1: nominal_bound; FIR: none, grid_worst_case), the synthesis
  bound and the analysis bound of the untruncated filter, grid worst case, nominal cost against the
  realisation and against the samples, solver status and which solver answered
* theorem1_refusal: robust-common on the printed polytope (not quadratically stable): seconds of the answer
  in process (designer loaded, as in the pulse server) and in a new `ilc pulse design` process, the rate
* speed.<figure>: issue 15's rows, each next to the baseline measured in the same run (the ilc_core package of
  --baseline REV, extracted from git into a temporary directory): theorem2 (robust-pdlf, printed polytope),
  theorem1_half and theorem2_half (robust-common / robust-pdlf on the half-size polytope, vertices Delta_i / 2,
  quadratically stable, where Theorem 1 is feasible; --no-half skips them). Every design runs in a fresh
  process, baseline and current alternately, --repeat times; seconds (wall) and cpu_seconds (process CPU time,
  both threads: less sensitive to other jobs on shared cores) are medians, the bounds and solvers those of the
  last run (they do not vary between runs)
* certificate_start: Theorem 2's main certificate LMI solved afresh vs its synthesis point verified as the start
  (analysis.robust_h2 start=): seconds and filter bounds
* grid_eval_s:  worst-case evaluation of one rational filter on the 101 x 101 masked grid (6831 models),
  filter Gramians (generator_costs) plus the exact cost of its 800-sample waveform (waveform_costs)
* cache_hit_ms: median of 20 identical cached requests (in-process; a new process adds the imports)
* sweep_s:      DoD sweep, 3 pulses x 5 channel models x 36 frequencies x 12 drops; with its spreads
Usage: python bench/bench_pulse.py [--methods nominal,robust-pdlf,robust-common,fir] [--no-half]
                                   [--repeat 3] [--baseline 24d1290]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
BASELINE = "24d1290"  # main before the issue-15 pulse work (IPM with a max-diagonal shift, 2 refinement steps)
SPEED = {"theorem2": ("robust-pdlf", False), "theorem1_half": ("robust-common", True),
         "theorem2_half": ("robust-pdlf", True)}


def design(method: str, **fields) -> tuple[dict, dict]:
    """End-to-end design (validation, ERA, model, SDP, certificate, grid costs) without the cache."""
    from ilc_core.pulse.design import DesignError, run_design
    from ilc_core.pulse.request import PulseRequest

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        r = run_design(PulseRequest(method=method, plant_preset="khalate2012", **fields).validate())
    except DesignError as exc:
        return {}, {"seconds": time.perf_counter() - t0, "success": False, "message": str(exc)}
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    cert, d = r["certificate"], r["details"]
    row = {"seconds": wall, "cpu_seconds": cpu, "solver_seconds": r["solve_seconds"] - d.get("analysis_seconds", 0.0),
           "certificate_seconds": d.get("analysis_seconds"), "gamma_upper": r["gamma_upper"],
           "nominal_bound": r["nominal_bound"], "synthesis_bound": cert.get("synthesis_bound"),
           "filter_bound": cert.get("filter_bound"), "grid_worst_case": r["grid_worst_case"],
           "nominal_cost": r["nominal_cost"], "nominal_cost_samples": r["nominal_cost_samples"],
           "status": r["solver_status"], "solver": d["solver"], "analysis_solver": d.get("analysis_solver"),
           "max_abs_u": float(np.max(np.abs(r["waveform"])))}
    return r, row


def speed_child(figure: str) -> dict:
    """One design of a speed figure in this process (the ilc_core on sys.path: current or baseline)."""
    from sim_plants.inkjet import channel

    method, half = SPEED[figure]
    fields = {}
    if half:
        vnum, vden = channel.vertex_models(0.5 * channel.vertices())
        fields = {"vertex_numerators": vnum.tolist(), "vertex_denominators": vden.tolist()}
    import cvxpy  # noqa: F401  (imported before the clock starts: 1.2 s, the same in both)

    import ilc_core

    return {**design(method, **fields)[1], "ilc_core": os.path.dirname(ilc_core.__file__)}


def speed(figures: list, repeat: int, baseline: str) -> dict:
    """Each figure for the baseline revision and the current tree, in fresh processes, alternately."""
    with tempfile.TemporaryDirectory(prefix="bench-pulse-baseline-") as tmp:
        archive = subprocess.run(["git", "-C", str(REPO), "archive", baseline, "src/ilc_core/ilc_core"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        paths = {"baseline": os.path.join(tmp, "src", "ilc_core"), "new": str(REPO / "src" / "ilc_core")}
        runs = {f: {k: [] for k in paths} for f in figures}
        for _ in range(repeat):
            for figure in figures:
                for kind, path in paths.items():
                    env = dict(os.environ, PYTHONPATH=os.pathsep.join([path, os.environ.get("PYTHONPATH", "")]))
                    out = subprocess.run([sys.executable, __file__, "--speed-child", figure], env=env,
                                         capture_output=True, text=True, timeout=900)
                    if out.returncode:
                        raise RuntimeError(f"{kind} {figure} failed:\n{out.stderr[-3000:]}")
                    row = json.loads(out.stdout.strip().splitlines()[-1])
                    if not row["ilc_core"].startswith(path):
                        raise RuntimeError(f"the {kind} run imported ilc_core from {row['ilc_core']}, not {path}")
                    runs[figure][kind].append(row)
    result = {}
    for figure, kinds in runs.items():
        result[figure] = {}
        for kind, rows in kinds.items():
            row = dict(rows[-1])
            for key in ("seconds", "cpu_seconds", "solver_seconds", "certificate_seconds"):
                values = [r[key] for r in rows if r.get(key) is not None]
                row[key] = float(np.median(values)) if values else None
                row[key + "_runs"] = values
            result[figure][kind] = row
        b, n = result[figure]["baseline"]["seconds"], result[figure]["new"]["seconds"]
        result[figure]["speedup"] = b / n if b and n else None
    result["baseline_revision"] = baseline
    return result


def certificate_start() -> dict:
    """Theorem 2 (printed polytope, order 8): the certificate's main LMI (the analysis of the filter's error system)
    solved afresh vs the synthesis point verified as its start (analysis.robust_h2 start=); seconds and bounds."""
    from threadpoolctl import threadpool_limits

    from ilc_core.pulse.analysis import error_systems, robust_h2
    from ilc_core.pulse.design import reference_for, synthesise
    from ilc_core.pulse.model import build_model
    from ilc_core.pulse.request import PulseRequest

    with threadpool_limits(1, user_api="blas"):
        req = PulseRequest(method="robust-pdlf", plant_preset="khalate2012").validate()
        model = build_model(req.numerator, req.denominator, req.vertex_numerators, req.vertex_denominators,
                            reference_for(req))
        sol = synthesise("robust-pdlf", model)
        A, B, C = error_systems((sol.A, sol.B, sol.C, sol.D), model.A_S, model.B_S, model.C_S,
                                (model.A_R, model.B_R, model.C_R))
        out = {}
        for name, start in (("solved", None), ("synthesis_start", sol.raw["analysis_point"])):
            t0 = time.perf_counter()
            bound = robust_h2(A, B, C, start=start)
            out[name] = {"seconds": time.perf_counter() - t0, "filter_bound": bound.value * model.ref_norm_sq,
                         "margin": bound.margin, "solver": bound.solver}
    return out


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
    parser.add_argument("--repeat", type=int, default=3, help="runs per speed figure and implementation")
    parser.add_argument("--baseline", default=BASELINE, help="git revision of the baseline ilc_core")
    parser.add_argument("--speed-child", metavar="FIGURE", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.speed_child:
        print(json.dumps(speed_child(args.speed_child)))
        return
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
    figures = [f for f in SPEED if not (args.no_half and SPEED[f][1])]
    out["speed"] = speed(figures, args.repeat, args.baseline)
    out["certificate_start"] = certificate_start()
    pulses["trapezoid"] = trapezoid(channel.PARAMS["surrogate_reference"])
    out["grid_eval_s"] = grid_eval()
    out["cache_hit_ms"] = cache_hit_ms()
    out["sweep"] = sweep(pulses)
    out["cpu_count"] = os.cpu_count()
    out["load_average_1min"] = os.getloadavg()[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
