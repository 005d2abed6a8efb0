"""`ilc discovery-server --ip ADDRESS [--port 11811] [--id 0]`: the Fast DDS discovery server of this venv.

Where multicast is off (docs/nodes.md, "Several hosts"), nodes find each other through this server:
they set ROS_DISCOVERY_SERVER=ADDRESS:PORT. The PyPI wheel's `fast-discovery-server` binary has no
library path of its own, so the command becomes it with its libraries (the venv's lib/ and the
ros_fastrtps wheel's .libs) on LD_LIBRARY_PATH. On a full ROS 2 install `fastdds discovery` is the same.
"""

from __future__ import annotations

import ipaddress
import os
import pathlib
import sys

from ilc_nodes.cli.common import CommandError


def register(sub):
    p = sub.add_parser("discovery-server", help="the Fast DDS discovery server (multicast-free discovery)",
                       description=__doc__.split("\n\n", 1)[1].replace("\n", " "))
    p.add_argument("--ip", required=True, help="address of this machine the server listens on (UDP)")
    p.add_argument("--port", type=int, default=11811, help="UDP port (default 11811)")
    p.add_argument("--id", type=int, default=0, help="server id 0..255 (default 0)")
    p.set_defaults(func=run)


def server_command(server_id: int, address: str, port: int, prefix: pathlib.Path | None = None) -> tuple[list, dict]:
    """(argv, extra environment) of the venv's discovery server listening on ``address``:``port``."""
    prefix = pathlib.Path(prefix or sys.prefix)
    exe = prefix / "bin" / "fast-discovery-server"
    if not exe.is_file():
        raise CommandError(f"{exe} not found: this environment's Fast DDS ships no discovery server")
    libs = [prefix / "lib", *sorted(prefix.glob("lib/python3*/site-packages/ros_fastrtps.libs"))]
    old = os.environ.get("LD_LIBRARY_PATH", "")
    ld = ":".join([str(p) for p in libs] + ([old] if old else []))
    return [str(exe), "-i", str(server_id), "-l", address, "-p", str(port)], {"LD_LIBRARY_PATH": ld}


def run(args):
    from ilc_nodes.cli.run import exec_node

    try:
        ipaddress.ip_address(args.ip)
    except ValueError:
        raise CommandError(f"--ip must be an IP address of this machine, got {args.ip!r}") from None
    if not 0 < args.port < 65536 or not 0 <= args.id <= 255:
        raise CommandError("--port must be 1..65535 and --id 0..255")
    argv, extra = server_command(args.id, args.ip, args.port)
    exec_node(argv, {**os.environ, **extra})
