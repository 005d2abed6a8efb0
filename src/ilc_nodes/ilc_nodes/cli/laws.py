"""`ilc laws PLANT` / `ilc laws --model-file FILE.yaml`: the laws of a plant and the options each one takes."""

from __future__ import annotations

from ilc_nodes.cli.common import CommandError, emit


def register(sub):
    from sim_plants.registry import plant_names

    p = sub.add_parser("laws", help="the learning laws of a plant and the options of each",
                       description="List the learning laws available for a built-in plant or a plant description "
                                   "file, the default law, and every option each law takes (--option KEY=VALUE of "
                                   "`ilc experiment`, the learner's law_options). Any other option is refused.")
    p.add_argument("plant", nargs="?", help=f"built-in plant: {', '.join(plant_names())}")
    p.add_argument("--model-file", metavar="FILE.yaml", help="a plant description file (docs/your_machine.md)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def laws_of(problem) -> dict:
    return {"plant": problem.name, "default_law": problem.default_law,
            "laws": {law: dict(problem.law_options.get(law, {})) for law in problem.laws},
            "not_applicable": dict(getattr(problem, "not_applicable", {}))}


def table(obj: dict) -> str:
    lines = [f"plant {obj['plant']}: laws (default {obj['default_law']})"]
    for law, options in obj["laws"].items():
        lines.append(f"  {law}" + ("" if options else "  (no options)"))
        lines += [f"      {key:<18} {text}" for key, text in options.items()]
    for law, reason in obj["not_applicable"].items():
        lines.append(f"  {law}: not applicable: {reason}")
    return "\n".join(lines)


def run(args):
    from ilc_nodes.cli.experiment import experiment_setup

    args.truth_file = None
    try:
        problem = experiment_setup(args)
    except (KeyError, ValueError, OSError) as exc:
        raise CommandError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from exc
    emit(laws_of(problem), args.json, table)
