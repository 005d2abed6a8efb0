"""`ilc experiment PLANT --law LAW --trials K`: offline run of a plant's truth model."""

from __future__ import annotations

import json

from ilc_nodes.cli.common import CommandError, emit


def register(sub):
    from sim_plants.registry import plant_names

    p = sub.add_parser("experiment", help="offline run of a plant's truth model with a learning law",
                       description="Run K trials of PLANT's truth simulation (or of a plant description "
                                   "file's truth, --model-file) under LAW, offline (no ROS). The same code "
                                   "runs in the ROS nodes.")
    p.add_argument("plant", nargs="?", help=f"built-in plant name: {', '.join(plant_names())}")
    p.add_argument("--model-file", metavar="FILE.yaml",
                   help="plant description file (docs/your_machine.md): the law learns on its model")
    p.add_argument("--truth-file", metavar="FILE.yaml",
                   help="with --model-file: simulate this file's truth instead of the model file's")
    p.add_argument("--law", help="learning law (default: the plant's default law)")
    p.add_argument("--trials", type=int, default=10, help="number of trials K (default 10)")
    p.add_argument("--reference", help="reference samples, .csv (last column) or .npy")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the truth plant (default 0)")
    p.add_argument("--model-error", type=float, default=None,
                   help="relative model error of the truth plant against the control model "
                        "(default: the plant's documented value)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="law option, value parsed as JSON when possible (repeatable)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def parse_options(items) -> dict:
    options = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CommandError(f"--option needs KEY=VALUE, got {item!r}")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return options


def table(result: dict) -> str:
    units = result.get("units", {})
    out, inp = (f" [{units[k]}]" if units.get(k) else "" for k in ("output", "input"))
    lines = [f"plant {result['plant']}  law {result['law']}  seed {result['seed']}",
             f"{'trial':>5}  {'NRMSE':>12}  {'RMS' + out:>12}  {'max |e|' + out:>12}  {'max |u|' + inp:>12}  "
             f"{'update ms':>9}"]
    for row, dt in zip(result["trials"], result["update_seconds"]):
        u_max = f"{row['max_abs_input']:>12.4e}" if "max_abs_input" in row else f"{'-':>12}"
        lines.append(f"{row['trial']:>5}  {row['nrmse']:>12.4e}  {row['rms']:>12.4e}  "
                     f"{row['max_abs']:>12.4e}  {u_max}  {1e3 * dt:>9.2f}")
    return "\n".join(lines)


def experiment_setup(args):
    """The setup of a built-in plant (PLANT) or of a description file (--model-file [--truth-file])."""
    from sim_plants.registry import get_setup

    if bool(args.plant) == bool(args.model_file):
        raise CommandError("give a built-in PLANT or --model-file FILE.yaml (exactly one)")
    if args.truth_file and not args.model_file:
        raise CommandError("--truth-file needs --model-file")
    if args.plant:
        return get_setup(args.plant)
    from sim_plants.described.setup import DescribedSetup

    return DescribedSetup(args.model_file, args.truth_file)


def run(args):
    from sim_plants.experiment import run_experiment

    try:
        setup = experiment_setup(args)
        law = args.law or setup.default_law
        result = run_experiment(setup, law, args.trials, seed=args.seed,
                                model_error=args.model_error, reference_path=args.reference,
                                options=parse_options(args.option))
    except (KeyError, ValueError, OSError) as exc:
        raise CommandError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from exc
    emit(result, args.json, table)
