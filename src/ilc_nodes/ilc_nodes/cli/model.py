"""`ilc model check FILE`: what the suite sees in a plant description file, before anything runs."""

from __future__ import annotations

import math

from ilc_nodes.cli.common import CommandError, emit


def register(sub):
    p = sub.add_parser("model", help="inspect a plant description file (docs/your_machine.md)",
                       description="Inspect a plant description file.")
    msub = p.add_subparsers(dest="model_command", metavar="check", required=True)
    c = msub.add_parser("check", help="poles, zeros, relative degree, DC gain, stability, applicable laws",
                        description="Check a plant description file: poles, zeros (non-minimum-phase ones "
                                    "flagged), relative degree, DC gain, stability, the laws that apply, the "
                                    "P-type monotone-convergence condition and its largest gain; optionally a "
                                    "Bode plot of the model (and of the truth when it differs).")
    c.add_argument("file", metavar="FILE.yaml", help="plant description file")
    c.add_argument("--plot", metavar="OUT.png", help="write a Bode plot of the model to this PNG")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=run)


def check(path) -> dict:
    """The report of ``ilc model check`` for one file (DescriptionError for a malformed file)."""
    from ilc_core.description.problem import DescribedProblem
    from ilc_core.lti.analysis import model_report, ptype_monotone

    problem = DescribedProblem.from_file(path)
    d = problem.description
    n = d.reference.size
    report = {"file": str(d.path), "name": d.name, "sample_time": d.sample_time, "samples": n,
              "units": dict(d.units), **model_report(d.model),
              "laws": list(problem.laws), "default_law": problem.default_law,
              "not_applicable": dict(problem.not_applicable),
              "ptype": ptype_monotone(d.model, n),
              "input_limits": [_finite_or_none(x) for x in d.input_limits], "rate_limit": d.rate_limit,
              "truth_differs": d.truth is not d.model}
    return report


def _finite_or_none(x: float):
    return x if math.isfinite(x) else None


def _complex(entry: dict) -> str:
    return f"{entry['re']:.6g}{entry['im']:+.6g}j" if entry["im"] else f"{entry['re']:.6g}"


def table(r: dict) -> str:
    units = r["units"]
    out, inp = units.get("output", ""), units.get("input", "")
    gain_unit, ptype_unit = (f" {out}/{inp}", f" {inp}/{out}") if out and inp else ("", "")
    zeros = ", ".join(_complex(z) + (" (non-minimum phase)" if z["non_minimum_phase"] else "")
                      for z in r["zeros"]) or "none"
    p = r["ptype"]
    ptype = p["message"].replace("gamma", "gain")
    if p["gamma_max"] is not None:
        ptype = (f"monotone for 0 < gain < {p['gamma_max']:.6g}{ptype_unit}; recommended "
                 f"{p['gamma_recommended']:.6g}{ptype_unit} (error norm x {p['contraction']:.4g} per trial at most)")
    dc = "infinite (integrator)" if r["dc_gain"] is None else f"{r['dc_gain']:.6g}{gain_unit}"
    lines = [f"{r['file']}: plant {r['name']}, T = {r['sample_time']:g} s, N = {r['samples']} samples",
             f"  order {r['order']}, relative degree {r['relative_degree']} sample(s), DC gain {dc}",
             f"  poles: {', '.join(_complex(x) for x in r['poles']) or 'none'}  "
             f"({'stable' if r['stable'] else 'NOT stable'})",
             f"  zeros: {zeros}",
             f"  P-type: {ptype}",
             f"  laws: {', '.join(r['laws'])} (default {r['default_law']})"]
    lines += [f"  not applicable: {law}: {why}" for law, why in r["not_applicable"].items()]
    return "\n".join(lines)


def run(args):
    from ilc_core.description.schema import DescriptionError

    try:
        report = check(args.file)
    except (DescriptionError, ValueError, OSError) as exc:
        raise CommandError(str(exc)) from exc
    if args.plot:
        report["plot"] = bode_plot(args.file, args.plot)
    emit(report, args.json, table)


def bode_plot(path, output) -> str:
    """Bode plot (magnitude [dB], phase [deg] over frequency [Hz] up to Nyquist) of the model and,
    when the file has a separate truth, of the truth; returns the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ilc_core.description.schema import load_description
    from ilc_core.lti.analysis import bode

    d = load_description(path)
    nyquist = 0.5 / d.sample_time
    freqs = np.logspace(np.log10(nyquist) - 4, np.log10(nyquist), 600)
    fig, (ax_mag, ax_phase) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    systems = [("model", d.model)] + ([("truth", d.truth)] if d.truth is not d.model else [])
    for label, system in systems:
        mag, phase = bode(system, freqs)
        ax_mag.semilogx(freqs, 20 * np.log10(np.maximum(mag, 1e-300)), label=label)
        ax_phase.semilogx(freqs, phase, label=label)
    units = d.units
    gain = f"{units.get('output', 'output')}/{units.get('input', 'input')}"
    ax_mag.set_ylabel(f"magnitude [dB re 1 {gain}]")
    ax_phase.set_ylabel("phase [deg]")
    ax_phase.set_xlabel("frequency [Hz]")
    ax_mag.set_title(f"{d.name}: Bode plot, T = {d.sample_time:g} s (Nyquist {nyquist:g} Hz)")
    for ax in (ax_mag, ax_phase):
        ax.grid(True, which="both", alpha=0.3)
        ax.axvline(nyquist, color="grey", lw=0.8)
    ax_mag.legend()
    fig.tight_layout()
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return str(output)
