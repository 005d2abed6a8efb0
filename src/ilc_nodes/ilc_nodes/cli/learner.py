"""`ilc learner reset|hold|resume [NS]`: call a learner's ~/reset and ~/hold services (like `ros2 service call`)."""

from __future__ import annotations

import sys

from ilc_nodes.cli.common import CommandError
from ilc_nodes.cli.monitor import domain_id, topic

ACTIONS = {"reset": "start learning again from the law's initial input (std_srvs/Trigger ~/reset)",
           "hold": "pause learning: the last feedforward stays in force (std_srvs/SetBool ~/hold true)",
           "resume": "resume learning after hold (std_srvs/SetBool ~/hold false)"}


def register(sub):
    p = sub.add_parser("learner", help="reset, hold or resume a running learner",
                       description="Call a running learner's services. Uses the ROS_DOMAIN_ID of the environment.\n"
                                   + "\n".join(f"  {k:<7} {v}" for k, v in ACTIONS.items()),
                       formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("action", choices=sorted(ACTIONS))
    p.add_argument("namespace", nargs="?", default="/", help="namespace of the learner, e.g. /printhead (default /)")
    p.add_argument("--node", default="learner", help="node name of the learner (default learner)")
    p.add_argument("--timeout", type=float, default=10.0, help="[s] wait this long for the service (default 10)")
    p.set_defaults(func=run)


def run(args):
    from std_srvs.srv import SetBool, Trigger

    from ilc_nodes.monitor import Monitor

    service = topic(args.namespace, f"{args.node}/{'reset' if args.action == 'reset' else 'hold'}")
    if args.action == "reset":
        srv, request = Trigger, Trigger.Request()
    else:
        srv, request = SetBool, SetBool.Request(data=args.action == "hold")
    monitor = Monitor(domain_id(), name="ilc_learner_cli")
    try:
        response = monitor.call(srv, service, request, timeout=args.timeout)
    except TimeoutError as exc:
        raise CommandError(f"{exc} (is a learner running in {args.namespace} on ROS_DOMAIN_ID {domain_id()}?)") \
            from None
    finally:
        monitor.close()
    if not response.success:
        raise CommandError(f"{service}: {response.message}")
    print(f"{service}: {response.message}", file=sys.stdout)
