"""`ilc log info|replay|export|plot PATH`: inspect, republish, export and plot trial logs."""

from __future__ import annotations

import subprocess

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
    pl = lsub.add_parser("plot", help="PNG: error norm vs trial (log scale), input/output overlays")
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
    p.set_defaults(func=lambda args: p.print_help())


def _table_info(obj):
    lines = [f"bag {obj['path']}  ({'complete' if obj['complete'] else 'incomplete: ' + obj['truncated_reason']})",
             f"{obj['message_count']} messages"]
    for t in obj["topics"]:
        lines.append(f"  {t['topic']:<32} {t['type']:<30} {t['count']:>6}")
    for p in obj["plants"]:
        ks = [r["trial"] for r in p["trials"]]
        lines.append(f"{p['topic']} (plant {p['plant']}): {len(ks)} trials"
                     + (f" {ks[0]}..{ks[-1]}" if ks else ""))
        lines.append(f"  {'trial':>5}  {'NRMSE':>12}  {'RMS':>12}  {'max |e|':>12}  stale")
        for r in p["trials"]:
            lines.append(f"  {r['trial']:>5}  {r['nrmse']:>12.4e}  {r['rms']:>12.4e}  {r['max_abs']:>12.4e}  "
                         f"{'yes' if r['stale'] else ''}")
    return "\n".join(lines)


def _load(func, *a):
    try:
        return func(*a)
    except (OSError, ValueError) as exc:
        raise CommandError(str(exc)) from exc


def run_info(args):
    from ilc_nodes import logview

    emit(_load(logview.info, args.path), args.json, _table_info)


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
    out = _load(logview.plot, args.path, args.output, trials, args.topic)
    emit({"png": out}, args.json, lambda o: f"wrote {o['png']}")


def run_replay(args):
    from ilc_nodes.graph import local_env, node_command, ros_args

    argv = node_command("replay") + ros_args(params={"bag": str(args.path), "rate": float(args.rate),
                                                     "step": bool(args.step), "prefix": args.prefix,
                                                     "wait_for_subscribers": args.wait_for_subscribers})
    try:
        code = subprocess.call(argv, env=local_env())
    except KeyboardInterrupt:
        code = 130
    if code not in (0, 130, -2):
        raise CommandError(f"replay exited with status {code}")
