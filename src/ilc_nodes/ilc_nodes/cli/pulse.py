"""`ilc pulse design|sweep|request`: robust actuation pulses for the inkjet channel (Khalate et al.).

design   offline design (ilc_core.pulse.request.design_pulse, on-disk cache); one JSON object with the
         DesignPulse response fields (request.RESPONSE_FIELDS: waveform [V], sample_time [s], gamma_upper,
         gamma_lower, grid_worst_case, nominal_bound, costs against the realised reference and against the
         samples [(m/s)^2], certificate, cached, ...) plus status (= solver_status); null where absent.
sweep    drop-on-demand simulation (sim_plants.inkjet.dod): the designed pulses and the plain trapezoid
         fired as trains at each DoD frequency on the nominal channel and every vertex; ejection velocities
         and their spread.
request  the same request as `design`, answered by the running design_pulse service (pulse_request.py).
"""

from __future__ import annotations

import numpy as np

from ilc_nodes.cli.common import CommandError, emit
from ilc_nodes.cli.pulse_files import read_reference, read_vertices

METHODS = ("nominal", "robust-common", "robust-pdlf", "fir")
SWEEP_PULSES = METHODS + ("trapezoid",)
DEFAULT_SWEEP = ("robust-pdlf", "nominal", "trapezoid")


def register(sub) -> None:
    text = "robust actuation pulses for the inkjet channel (Khalate et al.)"
    p = sub.add_parser("pulse", help=text, description=text)
    cmds = p.add_subparsers(dest="pulse_command", metavar="design|sweep|request")
    p.set_defaults(func=lambda args: p.print_help())

    d = cmds.add_parser("design", help="design one pulse offline", description="Design one actuation pulse "
                        "offline (cached on disk by a hash of the request; $ILC_CACHE_DIR).")
    _design_options(d)
    d.add_argument("--no-cache", action="store_true", help="ignore and do not write the on-disk cache")
    d.add_argument("--plot", metavar="FILE.png", help="PNG: waveform [V], velocity on every model and error per "
                   "model [m/s] against y_ref, time in us")
    d.add_argument("--output", metavar="FILE.csv", help="write the waveform as CSV: t_s, u_V")
    d.set_defaults(func=run_design)

    r = cmds.add_parser("request", help="the same request through the running design_pulse service",
                        description="Send a pulse-design request to the running design_pulse service.")
    _design_options(r)
    r.add_argument("--service", default="/design_pulse", help="service name (default /design_pulse)")
    r.add_argument("--timeout", type=float, default=120.0, help="seconds to wait for the answer (default 120)")
    r.set_defaults(func=run_request)

    s = cmds.add_parser("sweep", help="DoD-frequency simulation of pulse trains",
                        description="Fire each pulse as a train at every DoD frequency, on the nominal channel "
                        "and on every vertex; report the ejection velocities and their spread.")
    s.add_argument("--dod", default=None, metavar="START:STOP:COUNT",
                   help="DoD frequencies [Hz], linearly spaced (default 5e3:40e3:36 from params.yaml)")
    s.add_argument("--method", action="append", choices=SWEEP_PULSES, default=None,
                   help="pulse to simulate, repeatable (default: robust-pdlf, nominal, trapezoid)")
    s.add_argument("--drops", type=int, default=None, help="pulses per train (default 12)")
    s.add_argument("--vertices", metavar="FILE", help="channel models: rows [Delta1, Delta2] (.csv/.npy)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--plot", metavar="FILE.png", help="PNG: ejection velocity vs DoD frequency per model, a panel "
                   "per pulse")
    s.set_defaults(func=run_sweep)


def _design_options(p) -> None:
    p.add_argument("--method", choices=METHODS, default="robust-pdlf", help="synthesis (default robust-pdlf)")
    p.add_argument("--preset", default="khalate2012", help="channel model preset (default khalate2012)")
    p.add_argument("--reference", metavar="FILE", help="y_ref samples [m/s] (.csv last column or .npy); "
                   "default: the documented surrogate")
    p.add_argument("--reference-order", type=int, default=0, help="ERA order of the reference (default 8)")
    p.add_argument("--pulse-length", type=int, default=0,
                   help="waveform samples (default 800 for rational pulses, 48 for fir)")
    p.add_argument("--voltage-limit", type=float, default=0.0,
                   help="bound on |u| [V]: a constraint for fir, a check for the others (default 0 = none)")
    p.add_argument("--vertices", metavar="FILE", help="uncertainty vertices: rows [Delta1, Delta2], relative "
                   "perturbations of a1, a2 (eq. 5-6; .csv/.npy); default: the paper's four")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def build_request(args):
    """The PulseRequest of the `design` options."""
    from ilc_core.pulse.request import PulseRequest

    req = PulseRequest(method=args.method, plant_preset=args.preset, reference_order=args.reference_order,
                       pulse_length=args.pulse_length, voltage_limit=args.voltage_limit)
    if args.reference:
        req.reference = read_reference(args.reference).tolist()
    if args.vertices:
        from sim_plants.inkjet.channel import vertex_models

        vnum, vden = vertex_models(read_vertices(args.vertices))
        req.vertex_numerators, req.vertex_denominators = vnum.tolist(), vden.tolist()
    return req


def response_json(result: dict) -> dict:
    """The JSON object of `pulse design` (the DesignPulse Response fields; status = solver status)."""
    from ilc_core.pulse.request import RESPONSE_FIELDS

    return {**{k: result[k] for k in RESPONSE_FIELDS}, "status": result["solver_status"]}


def run_design(args) -> None:
    from ilc_core.pulse.request import design_pulse
    from ilc_nodes.cli.progress import stage
    from ilc_nodes.cli.pulse_request import table

    if args.pulse_length < 0 or args.reference_order < 0:
        raise CommandError("--pulse-length and --reference-order must be >= 0")
    request = build_request(args)
    with stage("ilc pulse design", f"designing the {args.method} pulse", args.json):
        obj = response_json(design_pulse(request, cache=not args.no_cache))
    emit(obj, args.json, table)
    if not obj["success"]:
        raise CommandError(f"pulse design failed: {obj['message']}")
    write_files(args, obj)


def write_files(args, obj: dict) -> None:
    """--output (waveform CSV) and --plot (waveform and responses on the nominal model and every vertex)."""
    from ilc_nodes.cli import pulse_plots

    if args.output:
        pulse_plots.write_waveform_csv(args.output, obj)
    if args.plot:
        from sim_plants.inkjet.channel import vertices as paper_vertices

        verts = read_vertices(args.vertices) if args.vertices else paper_vertices()
        pulse_plots.design_png(args.plot, obj, args.method, np.vstack([[0.0, 0.0], verts]))


def run_request(args) -> None:
    from ilc_nodes.cli import pulse_request

    pulse_request.run(args)


def parse_dod(text: str) -> np.ndarray:
    """START:STOP:COUNT [Hz] -> linearly spaced frequencies; CommandError for a bad spec."""
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise CommandError(f"--dod {text!r}: expected START:STOP:COUNT, e.g. 5e3:40e3:36") from None
    if not (np.isfinite(start) and np.isfinite(stop) and 0 < start <= stop) or count < 1:
        raise CommandError(f"--dod {text!r}: need 0 < START <= STOP [Hz] and COUNT >= 1")
    return np.linspace(start, stop, count)


def sweep_pulses(names, vertices=None) -> dict:
    """Waveforms of the named pulses: designs (cached) for the khalate2012 preset, or the trapezoid."""
    from ilc_core.pulse.reference import trapezoid
    from ilc_core.pulse.request import PulseRequest, design_pulse
    from sim_plants.inkjet.channel import PARAMS, vertex_models

    pulses = {}
    for name in names:
        if name == "trapezoid":
            pulses[name] = trapezoid(PARAMS["surrogate_reference"])
            continue
        req = PulseRequest(method=name, plant_preset="khalate2012")
        if vertices is not None:
            vnum, vden = vertex_models(vertices)
            req.vertex_numerators, req.vertex_denominators = vnum.tolist(), vden.tolist()
        result = design_pulse(req)
        if not result["success"]:
            raise CommandError(f"pulse design {name} failed: {result['message']}")
        pulses[name] = np.asarray(result["waveform"])
    return pulses


def run_sweep(args) -> None:
    from sim_plants.inkjet import dod
    from sim_plants.inkjet.channel import vertices as paper_vertices
    from sim_plants.inkjet.setup import design_reference

    freqs = dod.default_frequencies() if args.dod is None else parse_dod(args.dod)
    if args.drops is not None and args.drops < 1:
        raise CommandError(f"--drops must be >= 1, got {args.drops}")
    verts = read_vertices(args.vertices) if args.vertices else None
    names = list(dict.fromkeys(args.method or DEFAULT_SWEEP))
    try:
        dod.period_samples(float(freqs[-1]))
    except ValueError as exc:
        raise CommandError(f"--dod: {exc}") from None
    from ilc_nodes.cli.progress import stage

    with stage("ilc pulse sweep", f"designing {', '.join(names)} and firing trains at {len(freqs)} DoD frequencies",
               args.json):
        pulses = sweep_pulses(names, verts)
        eject = dod.eject_sample(design_reference(400))
        deltas = np.vstack([[0.0, 0.0], paper_vertices() if verts is None else verts])
        obj = {"frequencies": freqs.tolist(), "eject_sample": eject,
               "drops": args.drops or dod.PARAMS["dod"]["drops"],
               "pulses": dod.compare(pulses, deltas, freqs, eject, args.drops)}
    emit(obj, args.json, _sweep_table)
    if args.plot:
        from ilc_nodes.cli.pulse_plots import sweep_png

        sweep_png(args.plot, obj)


def _sweep_table(obj: dict) -> str:
    f = obj["frequencies"]
    lines = [f"DoD sweep {f[0]:g}..{f[-1]:g} Hz ({len(f)} frequencies, {obj['drops']} drops, ejection at sample "
             f"{obj['eject_sample']}); spread of the ejection velocity [m/s] per model (nominal, vertices):"]
    for name, p in obj["pulses"].items():
        spreads = ", ".join(f"{m['spread']:.4f}" for m in p["models"])
        lines.append(f"  {name:12s} worst {p['worst_spread']:.4f} (relative {p['worst_relative_spread']:.4f})  "
                     f"[{spreads}]  max |u| {p['max_abs_u']:.4g} V")
    return "\n".join(lines)
