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
    p.add_argument("--law", help="learning law, or several separated by commas (each runs on the same truth "
                                  "and seed; default: the plant's default law)")
    p.add_argument("--trials", type=int, default=10, help="number of trials K (default 10)")
    p.add_argument("--reference", help="reference samples, .csv (last column) or .npy")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the truth plant (default 0)")
    p.add_argument("--model-error", type=float, default=None,
                   help="relative model error of the truth plant against the control model "
                        "(default: the plant's documented value)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="law option, value parsed as JSON when possible (repeatable); `ilc laws PLANT` lists the "
                        "options of each law, any other is refused")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (with several laws: {\"runs\": [one object per law]})")
    p.add_argument("--plot", metavar="FILE.png", help="write a PNG of NRMSE per trial (every law overlaid)")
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
    from ilc_nodes.cli.progress import Counter
    from sim_plants.experiment import run_experiment
    from sim_plants.trial_loop import TRIAL_PROGRESS

    try:
        setup = experiment_setup(args)
        laws = [law.strip() for law in (args.law or setup.default_law).split(",") if law.strip()]
        if not laws:
            raise CommandError("--law needs at least one law name")
        for law in laws:
            setup.check_law(law)
        results = []
        for law in laws:
            counter = Counter("ilc experiment", f"{setup.name} {law}: trial", args.json)
            token = TRIAL_PROGRESS.set(show_nrmse(counter))
            try:
                results.append(run_experiment(setup, law, args.trials, seed=args.seed,
                                              model_error=args.model_error, reference_path=args.reference,
                                              options=parse_options(args.option)))
            finally:
                TRIAL_PROGRESS.reset(token)
                counter.done()
    except (KeyError, ValueError, OSError) as exc:
        raise CommandError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from exc
    if args.plot:
        plot(args.plot, results)
    if len(results) == 1:
        emit(results[0], args.json, table)
    else:
        emit({"runs": results}, args.json, lambda obj: "\n\n".join(table(r) for r in obj["runs"]))


def show_nrmse(counter):
    """A TRIAL_PROGRESS callback: the counter with the trial's NRMSE."""
    return lambda done, total, row: counter(done, total, f"NRMSE {row['nrmse']:.3g}")


def plot(path: str, results: list[dict]) -> None:
    """PNG of NRMSE per trial, one curve per law (ilc_nodes.plots)."""
    from ilc_nodes.plots import Series, nrmse_png

    series = [Series(f"law {r['law']}", [row["trial"] for row in r["trials"]], [row["nrmse"] for row in r["trials"]])
              for r in results]
    first = results[0]
    title = f"{first['plant']}: offline experiment, seed {first['seed']}"
    try:
        nrmse_png(path, series, title)
    except OSError as exc:
        raise CommandError(f"cannot write {path}: {exc.strerror or exc}") from exc
