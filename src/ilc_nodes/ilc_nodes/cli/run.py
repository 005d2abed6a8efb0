"""`ilc run NODE [--ros-args ...]`: start one node in the foreground (the local `ros2 run`)."""

from __future__ import annotations

import os
import subprocess

from ilc_nodes.cli.common import CommandError


def register(sub):
    from ilc_nodes.graph import NODES

    p = sub.add_parser("run", help="start one node (the local `ros2 run`)",
                       description="Start one node in the foreground; everything after NODE is passed to it "
                                   "(e.g. --ros-args -p law:=ptype -r __ns:=/lag). Nodes: " + ", ".join(sorted(NODES)),
                       prefix_chars="-")
    p.add_argument("node", help="node executable: " + ", ".join(sorted(NODES)))
    p.add_argument("node_args", nargs="*", help="arguments passed to the node (--ros-args ...)")
    p.set_defaults(func=run, accepts_extra=True)


def run(args):
    from ilc_nodes.graph import local_env, node_command

    try:
        argv = node_command(args.node)
    except KeyError as exc:
        raise CommandError(exc.args[0]) from exc
    env = local_env()
    if "ROS_DOMAIN_ID" not in os.environ:
        env.pop("ROS_DOMAIN_ID", None)  # `ros2 run` semantics: the user's domain (default 0)
    argv += list(args.node_args) + list(args.extra)
    try:
        code = subprocess.call(argv, env=env)
    except KeyboardInterrupt:
        code = 130
    if code not in (0, 130, -2):
        raise CommandError(f"{args.node} exited with status {code}")
