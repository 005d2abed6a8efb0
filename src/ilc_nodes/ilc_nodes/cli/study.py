"""`ilc study SPEC.yaml`: a Monte Carlo study (plant x laws x model-error bins x seeds) on Dask (docs/study.md)."""

from __future__ import annotations

import contextlib
import math
import os
import pathlib
import time

from ilc_nodes.cli.common import CommandError, emit

PROGRAM = "ilc study"


def register(sub):
    p = sub.add_parser("study", help="Monte Carlo study of laws over model-error bins, on local or remote workers",
                       description="Run a study file's tasks (one law on one truth model, all its trials) on a "
                                   "local Dask cluster or a running Dask scheduler, append one CSV row per task, "
                                   "print the convergence summary. Rerunning with the same -o resumes: tasks "
                                   "already in the file are not run again (docs/study.md).")
    p.add_argument("spec", metavar="SPEC.yaml", help="study file (examples/studies/*.yaml)")
    p.add_argument("-o", "--output", metavar="results.csv",
                   help="result table, one row per task (default: <study name>.csv in this folder)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786",
                   help="address of a running Dask scheduler (default: a local cluster of --workers processes)")
    p.add_argument("--workers", type=int, default=None,
                   help=f"worker processes of the local cluster (default: the CPU count, here {os.cpu_count()})")
    p.add_argument("--plot", metavar="FILE.png", help="write a histogram of the per-task convergence rate per law")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def run(args):
    from ilc_core.study.results import ResultsError
    from ilc_core.study.spec import load_spec
    from ilc_core.study.tasks import task_list
    from sim_plants.study.engine import check_study

    if args.scheduler and args.workers is not None:
        raise CommandError("--workers sizes the local cluster; with --scheduler the scheduler's workers run the tasks")
    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers must be >= 1, got {args.workers}")
    try:
        spec = load_spec(args.spec)
        check_study(spec)
        tasks = task_list(spec)
        output = pathlib.Path(args.output or f"{spec.name}.csv")
        done = finished_rows(output, tasks)
    except (ValueError, ResultsError) as exc:
        raise CommandError(str(exc)) from None
    todo = [t for t in tasks if t.task_id not in done]
    start = time.monotonic()
    workers = run_todo(args, output, todo, done)
    result = summary(spec, args, output, tasks, done, len(todo), workers, time.monotonic() - start)
    if args.plot:
        plot(args.plot, spec, list(done.values()))
    emit(result, args.json, table)


def finished_rows(output: pathlib.Path, tasks) -> dict[str, dict]:
    """Rows of ``output`` (if it exists) that belong to this study's tasks, by task id; a row of the same task id
    computed for another definition (other trials, tolerance, range, options) is refused, not mixed in."""
    from ilc_core.study.aggregate import unique_rows
    from ilc_core.study.results import read_rows

    if not output.exists():
        return {}
    by_id = {t.task_id: t for t in tasks}
    done = {}
    for row in unique_rows(read_rows(output)):
        task = by_id.get(row["task_id"])
        if task is None:
            continue
        if row["task_hash"] != task.task_hash:
            raise ValueError(f"{output}: task {task.task_id} was computed for another study definition; "
                             "write to another file (-o) or remove this one")
        done[task.task_id] = row
    return done


def run_todo(args, output, todo, done: dict) -> int:
    """Run the unfinished tasks, appending each row to ``output`` as it arrives; the number of workers used
    (0 when every task was already in the file: no engine is started)."""
    if not todo:
        return 0
    from ilc_core.study.results import append_row, open_table
    from ilc_nodes.cli.progress import Counter, stage
    from sim_plants.study.engine import EngineError, engine, run_tasks

    total = len(done) + len(todo)
    counter = Counter(PROGRAM, "tasks", args.json)

    def on_row(row):
        done[row["task_id"]] = row
        append_row(handle, writer, row)
        counter(len(done), total, f"{row['task_id']} {'converged' if row['converged'] else 'not converged'}")

    try:
        handle, writer = open_table(output)
    except OSError as exc:
        raise CommandError(f"cannot write {output}: {exc.strerror or exc}") from None
    try:
        with contextlib.ExitStack() as stack:
            with stage(PROGRAM, "starting the engine", args.json):
                client = stack.enter_context(engine(args.scheduler, args.workers or os.cpu_count() or 1))
            workers = len(client.scheduler_info()["workers"])
            run_tasks(client, todo, on_row)
    except EngineError as exc:
        raise CommandError(str(exc)) from None
    finally:
        handle.close()
        counter.done()
    return workers


def summary(spec, args, output, tasks, done, ran, workers, wall) -> dict:
    from ilc_core.study.aggregate import summarise
    from ilc_core.study.results import finite_or_none

    stats = summarise([done[t.task_id] for t in tasks if t.task_id in done], spec.law_names)
    for law in stats["laws"].values():
        law.update({k: finite_or_none(v) for k, v in law.items()})
    return {"study": spec.name, "plant": spec.plant_label, "laws": list(spec.law_names), "trials": spec.trials,
            "tolerance": spec.tolerance, "model_error": {"range": list(spec.error_range), "bins": spec.bins,
                                                         "models_per_bin": spec.models_per_bin},
            "seeds": list(spec.seeds), "tasks": len(tasks), "ran": ran, "resumed": len(tasks) - ran,
            "results": str(output), "engine": args.scheduler or "local", "workers": workers,
            "wall_s": wall, **stats}


def _number(x, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def table(result: dict) -> str:
    lines = [f"study {result['study']}: {result['plant']}, {result['tasks']} tasks ({result['models']} truth models "
             f"x {len(result['laws'])} laws), {result['trials']} trials, tolerance {result['tolerance']:g}",
             f"{'law':<16} {'tasks':>6} {'converged':>9} {'fraction':>8} {'R mean':>7} {'R sd':>6} {'ratios':>7} "
             f"{'mean l*':>7}"]
    for name, law in result["laws"].items():
        fraction = _number(law["converged_fraction"], ".3f")
        lines.append(f"{name:<16} {law['tasks']:>6} {law['converged']:>9} {fraction:>8}"
                     f" {_number(law['rate_mean'], '.3f'):>7} {_number(law['rate_sd'], '.3f'):>6} "
                     f"{law['rate_ratios']:>7} {_number(law['mean_first_converged_trial'], '.2f'):>7}")
    lines.append(f"R over the {result['common_converged']} truth models on which every law converged (eq. 4.60)")
    lines.append(f"ran {result['ran']} tasks ({result['resumed']} from the file) in {result['wall_s']:.1f} s on "
                 f"{result['workers']} workers ({result['engine']}); rows in {result['results']}")
    return "\n".join(lines)


def plot(path: str, spec, rows: list[dict]) -> None:
    """Histogram of the per-task convergence rate of each law over the set C (ilc_nodes.plots)."""
    from ilc_core.study.aggregate import common_models
    from ilc_nodes.plots import agg, save

    common = common_models(rows, spec.law_names)
    plt = agg()
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for law in spec.law_names:
        rates = [r["rate"] for r in rows if r["law"] == law and (r["seed"], r["bin"], r["model"]) in common
                 and math.isfinite(r["rate"])]
        ax.hist(rates, bins=40, range=(0.0, 1.5), alpha=0.6, label=f"{law} ({len(rates)} runs)")
    ax.set_xlabel("mean transient convergence rate of a run, NRMSE_l / NRMSE_(l-1), l = 1..l* (eq. 4.60)")
    ax.set_ylabel("runs")
    ax.set_title(f"{spec.name}: {spec.plant_label}, {len(common)} truth models where every law converged")
    ax.legend(fontsize=8)
    try:
        save(fig, path)
    except OSError as exc:
        raise CommandError(f"cannot write {path}: {exc.strerror or exc}") from None
