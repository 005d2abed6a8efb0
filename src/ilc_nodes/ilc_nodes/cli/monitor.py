"""`ilc monitor [NS]`: live trials of a learner from its learning_status topic (the suite's `ros2 topic echo`).

One table row per processed trial (trial, NRMSE, RMS and max error in the plant's output unit,
update time, state, message), one JSON object per line with --json, or a PNG of NRMSE per trial
rewritten after every trial with --plot FILE.png. The learner's QoS keeps the last 100 statuses, so a
monitor started late shows the recent history first.
"""

from __future__ import annotations

import os
import sys
import time

from ilc_nodes.cli.common import CommandError

STATES = ("learning", "converged", "diverging", "held")
HEADER = f"{'trial':>6}  {'NRMSE':>10}  {'RMS error':>14}  {'max error':>14}  {'update':>9}  state"


def register(sub):
    p = sub.add_parser("monitor", help="live trials of a learner (learning_status)",
                       description="Show the trials a learner processes, live, from NS/learning_status. "
                                   "Uses the ROS_DOMAIN_ID of the environment (ilc demo prints its own).")
    p.add_argument("namespace", nargs="?", default="/", help="namespace of the learner, e.g. /printhead (default /)")
    p.add_argument("--count", type=int, default=0, help="stop after this many trials (0 = until Ctrl-C)")
    p.add_argument("--timeout", type=float, default=0.0,
                   help="[s] give up when no trial arrives for this long (0 = wait for ever)")
    p.add_argument("--json", action="store_true", help="one JSON object per trial instead of the table")
    p.add_argument("--plot", metavar="FILE.png", help="rewrite a PNG of NRMSE per trial after every trial")
    p.set_defaults(func=run)


def topic(namespace: str, name: str) -> str:
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def domain_id() -> int:
    text = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    try:
        value = int(text)
    except ValueError:
        raise CommandError(f"ROS_DOMAIN_ID must be an integer, got {text!r}") from None
    if not 0 <= value <= 232:
        raise CommandError(f"ROS_DOMAIN_ID must be in 0..232, got {value}")
    return value


def output_unit(plant: str) -> str:
    """The plant's output unit when it is a built-in plant ('' when unknown: the status does not carry it)."""
    from sim_plants.registry import plant_units

    return plant_units(plant).get("output", "")


def row(msg, unit: str) -> dict:
    return {"trial": int(msg.trial), "plant": msg.plant, "law": msg.law, "nrmse": msg.nrmse,
            "error_rms": msg.error_rms, "error_max": msg.error_max, "update_seconds": msg.update_seconds,
            "state": STATES[msg.state] if msg.state < len(STATES) else str(msg.state),
            "message": msg.message, "units": {"error_rms": unit, "error_max": unit, "update_seconds": "s"}}


def table_line(r: dict) -> str:
    unit = r["units"]["error_rms"]
    err = f"{r['error_rms']:10.3e} {unit:<3}"
    top = f"{r['error_max']:10.3e} {unit:<3}"
    line = (f"{r['trial']:>6}  {r['nrmse']:>10.3e}  {err:>14}  {top:>14}  "
            f"{r['update_seconds'] * 1e3:>6.1f} ms  {r['state']}")
    return line + (f"  ({r['message']})" if r["message"] else "")


def run(args):
    import json

    from ilc_topics.qos import STATUS_QOS, STATUS_TOPIC

    from ilc_msgs.msg import LearningStatus
    from ilc_nodes.monitor import Monitor

    name = topic(args.namespace, STATUS_TOPIC)
    monitor = Monitor(domain_id(), name="ilc_monitor_cli")
    rows: list[dict] = []
    units: dict[str, str] = {}
    try:
        monitor.subscribe(name, LearningStatus, STATUS_QOS)
        if not args.json:
            print(f"monitor: {name} (ROS_DOMAIN_ID {domain_id()}); Ctrl-C stops", file=sys.stderr)
            print(HEADER, flush=True)
        seen = 0
        last = time.monotonic()
        while not args.count or seen < args.count:
            new = monitor.messages(name)[seen:]
            if not new:
                if args.timeout and time.monotonic() - last > args.timeout:
                    raise CommandError(f"no trial on {name} for {args.timeout:g} s")
                time.sleep(0.05)
                continue
            last = time.monotonic()
            for msg in new[: (args.count - seen) if args.count else None]:
                unit = units.setdefault(msg.plant, output_unit(msg.plant))
                r = row(msg, unit)
                rows.append(r)
                print(json.dumps(r, allow_nan=True) if args.json else table_line(r), flush=True)
                seen += 1
            if args.plot:
                write_png(args.plot, rows)
    except KeyboardInterrupt:
        pass
    finally:
        monitor.close()


def write_png(path: str, rows: list[dict]) -> None:
    """NRMSE per trial so far, held and diverging trials marked (ilc_nodes.plots)."""
    from ilc_nodes.plots import Series, nrmse_png

    marks = {state: [r["trial"] for r in rows if r["state"] == state] for state in ("held", "diverging")}
    last = rows[-1]
    nrmse_png(path, [Series(f"{last['plant']}, law {last['law']}", [r["trial"] for r in rows],
                            [r["nrmse"] for r in rows], marks)], title="ilc monitor: live trials")
