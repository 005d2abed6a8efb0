"""`ilc log info|replay|export|plot|reindex PATH`: inspect, republish, export, plot and repair trial logs."""

from __future__ import annotations

import shlex

from ilc_nodes.cli.common import CommandError, emit


def register(sub):
    p = sub.add_parser("log", help="inspect, replay, export and plot MCAP trial logs",
                       description="Work with the bags written by the trial logger (a directory with "
                                   "metadata.yaml + .mcap, a log directory holding one such bag as "
                                   "`ilc demo --log DIR` leaves, or the .mcap file).")
    lsub = p.add_subparsers(dest="log_command", metavar="ACTION")
    i = lsub.add_parser("info", help="topics, message counts, trials and per-trial error")
    i.add_argument("path")
    i.add_argument("--json", action="store_true", help="print one JSON object")
    i.set_defaults(func=run_info)
    e = lsub.add_parser("export", help="export trials and learning status to CSV files")
    e.add_argument("path")
    e.add_argument("--csv", required=True, metavar="DIR", help="output directory")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=run_export)
    pl = lsub.add_parser("plot", help="PNG: error norm vs trial (log scale), input/output overlays; for a mu-RD "
                         "log also FILE_path.png: XY path and contour error")
    pl.add_argument("path")
    pl.add_argument("-o", "--output", required=True, metavar="FILE.png")
    pl.add_argument("--trials", default="", help="comma-separated trials to overlay (default first, middle, last)")
    pl.add_argument("--topic", default=None, help="Trial topic to overlay (default: the first)")
    pl.add_argument("--json", action="store_true", help="print one JSON object")
    pl.set_defaults(func=run_plot)
    r = lsub.add_parser("replay", help="republish a log (recorded timing, --rate, or --step)")
    r.add_argument("path")
    r.add_argument("--rate", type=float, default=1.0,
                   help="speed factor of the recorded timing; 0 = as fast as possible")
    r.add_argument("--step", action="store_true", help="step trial by trial (Enter, or the replay/step service)")
    r.add_argument("--prefix", default="", help="publish under this namespace prefix, e.g. /replay")
    r.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                   help="start once every Trial topic has N subscribers (at most 30 s)")
    r.set_defaults(func=run_replay)
    x = lsub.add_parser("reindex", help="repair a bag that was not finalised (the local `ros2 bag reindex`)",
                        description="Rewrite a bag whose logger was killed (no summary or footer: rosbags, "
                                    "ros2 bag and Foxglove refuse it) from every complete chunk, with summary, "
                                    "footer and metadata.yaml. Only for a bag that no logger writes any more.")
    x.add_argument("path", help="bag directory, log directory holding one bag, or .mcap file")
    x.add_argument("--json", action="store_true", help="print one JSON object")
    x.set_defaults(func=run_reindex)
    p.set_defaults(func=lambda args: p.print_help())


def _table_info(obj):
    state = "complete" if obj["complete"] else "NOT FINALISED: " + obj["truncated_reason"]
    lines = [f"bag {obj['path']}  ({state})"]
    if obj["repair"]:
        lines.append(f"no footer (the logger was killed or is still writing); once no logger writes it, "
                     f"repair it with: {obj['repair']}")
    lines.append(f"{obj['message_count']} messages")
    for t in obj["topics"]:
        lines.append(f"  {t['topic']:<32} {t['type']:<30} {t['count']:>6}")
    for p in obj["plants"]:
        ks = [r["trial"] for r in p["trials"]]
        lines.append(f"{p['topic']} (plant {p['plant']}): {len(ks)} trials"
                     + (f" {ks[0]}..{ks[-1]}" if ks else ""))
        lines += _duplicates_line(p["duplicates"])
        lines.append(f"  {'trial':>5}  {'NRMSE':>12}  {'RMS':>12}  {'max |e|':>12}  stale")
        for r in p["trials"]:
            lines.append(f"  {r['trial']:>5}  {r['nrmse']:>12.4e}  {r['rms']:>12.4e}  {r['max_abs']:>12.4e}  "
                         f"{'yes' if r['stale'] else ''}")
    return "\n".join(lines)


def _duplicates_line(dups) -> list[str]:
    if not dups["count"]:
        return []
    line = (f"  {dups['count']} duplicate Trial message(s) for {len(dups['trials'])} trial index(es) "
            f"{_ranges(dups['trials'])}; rows show the first one")
    if dups["differing"]:
        line += f"; different data under {_ranges(dups['differing'])} (a restarted plant?)"
    return [line]


def _ranges(ks: list[int]) -> str:
    """[0, 1, 2, 5] -> '0..2, 5'."""
    parts, start = [], 0
    for i in range(1, len(ks) + 1):
        if i == len(ks) or ks[i] != ks[i - 1] + 1:
            parts.append(str(ks[start]) if start == i - 1 else f"{ks[start]}..{ks[i - 1]}")
            start = i
    return ", ".join(parts)


def _load(func, *a):
    try:
        return func(*a)
    except OSError as exc:
        raise CommandError(f"{exc.filename}: {exc.strerror}" if exc.filename and exc.strerror else str(exc)) from exc
    except ValueError as exc:
        raise CommandError(str(exc)) from exc


def repair_command(path) -> str:
    return f"./ilc log reindex {shlex.quote(str(path))}"


def run_info(args):
    from ilc_nodes import logview

    obj = _load(logview.info, args.path)
    obj["repair"] = None if obj["complete"] else repair_command(args.path)
    emit(obj, args.json, _table_info)


def run_export(args):
    from ilc_nodes import logview

    files = _load(logview.export_csv, args.path, args.csv)
    emit({"files": files}, args.json, lambda o: "\n".join(o["files"]))


def run_plot(args):
    from ilc_nodes import logview

    try:
        trials = [int(x) for x in args.trials.split(",") if x.strip()]
    except ValueError as exc:
        raise CommandError(f"--trials needs comma-separated integers: {exc}") from exc
    out = {"png": _load(logview.plot, args.path, args.output, trials, args.topic)}
    if _load(logview.murd_axes, _load(logview.load, args.path)):
        stem = args.output[:-4] if args.output.endswith(".png") else args.output
        out["path_png"] = _load(logview.path_plot, args.path, stem + "_path.png", trials)
    emit(out, args.json, lambda o: "\n".join(f"wrote {v}" for v in o.values()))


def run_replay(args):
    from ilc_nodes.cli.run import exec_node, user_env
    from ilc_nodes.graph import node_command, ros_args

    argv = node_command("replay") + ros_args(params={"bag": str(args.path), "rate": float(args.rate),
                                                     "step": bool(args.step), "prefix": args.prefix,
                                                     "wait_for_subscribers": args.wait_for_subscribers})
    exec_node(argv, user_env())


def run_reindex(args):
    from ilc_nodes.bag import mcap_path, reindex

    result = _load(reindex, args.path)
    counts = {}
    for m in result.messages:
        counts[m.topic] = counts.get(m.topic, 0) + 1
    file = mcap_path(args.path)
    meta = file.parent / "metadata.yaml"
    obj = {"path": str(file), "metadata": str(meta) if meta.is_file() else None, "was_complete": result.complete,
           "truncated_reason": result.error, "message_count": len(result.messages), "topics": counts}
    emit(obj, args.json, _table_reindex)


def _table_reindex(obj):
    before = "had its footer already" if obj["was_complete"] else f"was cut short ({obj['truncated_reason']})"
    lines = [f"rewrote {obj['path']} with summary and footer" + (" and metadata.yaml" if obj["metadata"] else "")
             + f": {obj['message_count']} messages; it {before}"]
    lines += [f"  {t:<32} {n:>6}" for t, n in obj["topics"].items()]
    return "\n".join(lines)
