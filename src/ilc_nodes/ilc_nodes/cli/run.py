"""`ilc run NODE [--ros-args ...]`: start one node in the foreground (the local `ros2 run`)."""

from __future__ import annotations

import os
import sys

from ilc_nodes.cli.common import CommandError


def register(sub):
    from ilc_nodes.graph import NODES

    p = sub.add_parser("run", help="start one node (the local `ros2 run`)",
                       description="Start one node in the foreground; everything after NODE is passed to it "
                                   "(e.g. --ros-args -p law:=ptype -r __ns:=/lag). The command becomes the node "
                                   "(same process): Ctrl-C and SIGTERM reach it directly and it shuts down in "
                                   "its own way. Nodes: " + ", ".join(sorted(NODES)),
                       prefix_chars="-")
    p.add_argument("node", help="node executable: " + ", ".join(sorted(NODES)))
    p.add_argument("node_args", nargs="*", help="arguments passed to the node (--ros-args ...)")
    p.set_defaults(func=run, accepts_extra=True)


def run(args):
    from ilc_nodes.graph import node_command

    try:
        argv = node_command(args.node)
    except KeyError as exc:
        raise CommandError(exc.args[0]) from exc
    exec_node(argv + list(args.node_args) + list(args.extra), user_env())


def user_env() -> dict:
    """The node's environment: localhost discovery unless the user chose otherwise, and the
    user's ROS_DOMAIN_ID (unset = 0, as under `ros2 run`), never a random one."""
    from ilc_nodes.graph import localhost_env

    return localhost_env()


def exec_node(argv: list[str], env: dict) -> None:
    """Replace this process by the node ``argv`` (does not return on success).

    The process keeps its pid, terminal and process group, so Ctrl-C (SIGINT to the group)
    and a SIGTERM to this pid reach the node itself, which finishes its own shutdown (the
    trial logger writes its bag's footer); nothing is left behind and the exit status is the
    node's. A child process would have to forward every signal and could be orphaned.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execve(argv[0], argv, env)
    except OSError as exc:
        raise CommandError(f"cannot start {' '.join(argv[:2])}: {exc.strerror}") from exc
