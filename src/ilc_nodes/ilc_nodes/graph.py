"""Starting nodes as separate processes: the local stand-in for `ros2 run` / `ros2 launch`.

ROS-free. A node is started from its ros2-run-compatible executable in the colcon install
tree (install/<pkg>/lib/<pkg>/<exe>) when it exists, else through its Python entry point.
"""

from __future__ import annotations

import os
import pathlib
import random
import signal
import subprocess
import sys

# executable -> (package, module, function)
NODES = {
    "plant": ("sim_plants", "sim_plants.nodes.plant_node", "main"),
    "printhead": ("sim_plants", "sim_plants.nodes.plant_node", "printhead_main"),
    "ejet": ("sim_plants", "sim_plants.nodes.plant_node", "ejet_main"),
    "murd": ("sim_plants", "sim_plants.nodes.plant_node", "murd_main"),
    "inkjet_channel": ("sim_plants", "sim_plants.nodes.plant_node", "inkjet_channel_main"),
    "learner": ("ilc_nodes", "ilc_nodes.learner_node", "main"),
    "pulse_server": ("ilc_nodes", "ilc_nodes.pulse_server_node", "main"),
    "trial_logger": ("ilc_nodes", "ilc_nodes.trial_logger_node", "main"),
    "replay": ("ilc_nodes", "ilc_nodes.replay_node", "main"),
    "foxglove_bridge": ("ilc_nodes", "ilc_nodes.foxglove_bridge", "main"),
    "learners": ("ilc_nodes", "ilc_nodes.fleet", "learners_main"),  # many learner nodes in one process
    "plants": ("ilc_nodes", "ilc_nodes.fleet", "plants_main"),  # many plant nodes in one process
}


def install_prefix() -> pathlib.Path | None:
    """The colcon install tree of the selected distribution (tools/env.sh sets ILC_WS)."""
    ws = os.environ.get("ILC_WS")
    candidates = [pathlib.Path(ws) / "install"] if ws else []
    distro = os.environ.get("ROS_DISTRO", "jazzy")
    candidates.append(pathlib.Path(__file__).resolve().parents[3] / "ros2_ws" / distro / "install")
    for c in candidates:
        if c.is_dir():
            return c
    return None


def node_command(name: str) -> list[str]:
    """argv that starts node ``name`` (see NODES)."""
    if name not in NODES:
        raise KeyError(f"unknown node {name!r}; nodes: {', '.join(sorted(NODES))}")
    pkg, module, func = NODES[name]
    prefix = install_prefix()
    if prefix is not None:
        exe = prefix / pkg / "lib" / pkg / name
        if exe.is_file() and os.access(exe, os.X_OK):
            return [sys.executable, str(exe)]
    return [sys.executable, "-c", f"import sys; from {module} import {func}; sys.exit({func}())"]


def ros_args(namespace: str = "", params: dict | None = None, name: str = "") -> list[str]:
    """--ros-args for a node: namespace, node name, parameters (bool/int/float/str/list)."""
    out = ["--ros-args"]
    if namespace:
        out += ["-r", f"__ns:={namespace}"]
    if name:
        out += ["-r", f"__node:={name}"]
    for key, value in (params or {}).items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, float):
            text = repr(value)
        elif isinstance(value, (list, tuple)):
            text = "[" + ",".join(f"'{v}'" if isinstance(v, str) else str(v) for v in value) + "]"
        elif isinstance(value, str):
            text = "'" + value.replace("'", "''") + "'"  # a YAML string, whatever it looks like
        else:
            text = str(value)
        out += ["-p", f"{key}:={text}"]
    return out


DOMAIN_IDS = range(1, 233)  # ROS_DOMAIN_IDs that are safe on Linux (ROS 2 docs: 0..232; 0 is everyone's default)
_RTPS_PORT_BASE, _RTPS_DOMAIN_GAIN = 7400, 250  # a domain's RTPS ports: 7400 + 250 d .. + 249 (DDSI-RTPS 9.6.1.1)


def free_domain_id() -> int:
    """A random ROS_DOMAIN_ID in DOMAIN_IDS that no process in this network namespace uses (none of its
    RTPS ports is bound to a UDP socket), so a private graph never meets another graph's nodes."""
    used = {(port - _RTPS_PORT_BASE) // _RTPS_DOMAIN_GAIN for port in _bound_udp_ports() if port >= _RTPS_PORT_BASE}
    free = [d for d in DOMAIN_IDS if d not in used]
    return random.choice(free or list(DOMAIN_IDS))


def _bound_udp_ports() -> set[int]:
    """Local ports of this network namespace's UDP sockets (/proc/net/udp, udp6; empty where absent)."""
    ports = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = pathlib.Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        ports.update(int(line.split()[1].rsplit(":", 1)[1], 16) for line in lines if line.strip())
    return ports


def localhost_env() -> dict:
    """This process's environment for a child node: localhost discovery unless the user chose otherwise,
    unbuffered output; the domain as the user set it."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def local_env(domain_id: int | None = None) -> dict:
    """localhost_env() on domain ``domain_id`` (None: the user's ROS_DOMAIN_ID, unset = a free random one)."""
    env = localhost_env()
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    elif "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(free_domain_id())
    return env


def stop_process(p: subprocess.Popen, sig=signal.SIGINT, timeout: float = 10.0) -> int:
    """Signal the process group of ``p`` (started with start_new_session), wait up to ``timeout`` [s],
    then SIGKILL it; its exit status."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            pass
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    return p.returncode


class Graph:
    """Processes started together and stopped together (SIGINT, then SIGKILL after a timeout)."""

    def __init__(self, env: dict, log_dir: pathlib.Path | None = None):
        self.env = env
        self.log_dir = log_dir
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, label: str, node: str, args: list[str]) -> subprocess.Popen:
        out = subprocess.DEVNULL
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = open(self.log_path(label), "w")
        p = subprocess.Popen(node_command(node) + args, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                             start_new_session=True)
        if out is not subprocess.DEVNULL:
            out.close()
        self.procs.append((label, p))
        return p

    def log_path(self, label: str) -> pathlib.Path:
        """The file the process ``label`` writes its output to (log_dir set)."""
        return self.log_dir / f"{label.replace('/', '_').replace(' ', '_')}.log"

    def dead(self) -> list[str]:
        return [f"{label} (exit {p.returncode})" for label, p in self.procs if p.poll() is not None]

    def stop(self, label_order: list[str] | None = None, timeout: float = 10.0) -> dict:
        """Stop processes (in ``label_order`` first, then the rest in reverse start order)."""
        order = [x for x in self.procs if label_order and x[0] in label_order]
        order.sort(key=lambda x: label_order.index(x[0]) if label_order else 0)
        order += [x for x in reversed(self.procs) if x not in order]
        return {label: stop_process(p, timeout=timeout) for label, p in order}
