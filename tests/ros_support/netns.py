"""A private LAN of network namespaces for multi-host tests: one "host" namespace per name, each with
one veth interface ``eth0`` whose peer sits on a Linux bridge inside a separate "switch" namespace.

Nothing is created in the caller's own network namespace: the bridge and every veth end live in the
namespaces made here, so the machine's interfaces, addresses and routes are never touched. All names
start with ``PREFIX`` and the creating process id (``ilcmh<pid>-<host>``), so that a later run can
remove what a crashed run left behind (``remove_stale``) without touching a concurrent live run.

Also the Fast DDS side of such a test: a profile that keeps every byte on UDP (processes in different
network namespaces still share /dev/shm, so Fast DDS would otherwise be free to use shared memory
between them) and the command line of the wheels' ``fast-discovery-server``.

Needs root (CAP_SYS_ADMIN, CAP_NET_ADMIN) and iproute2 (`ip`). Errors are ``NetnsError`` naming the
command that failed and its output.
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import shutil
import subprocess

PREFIX = "ilcmh"
SUBNET = "10.231.0"          # hosts get SUBNET.1, .2, ... /24 (only inside the private bridge)
MULTICAST = "224.0.0.0/4"    # DDS simple discovery uses 239.255.0.1


class NetnsError(RuntimeError):
    """A namespace, veth or bridge command failed (message: the command and its output)."""


def run_ip(*args: str) -> str:
    """Run ``ip ARGS`` and return its stdout; NetnsError with the command and stderr on failure."""
    if shutil.which("ip") is None:
        raise NetnsError("the 'ip' command (iproute2) is not installed: network namespaces cannot be created")
    cmd = ["ip", *args]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        raise NetnsError(f"`{' '.join(cmd)}` failed (exit {done.returncode}): {done.stderr.strip()}")
    return done.stdout


def list_namespaces() -> list[str]:
    """Names of the named network namespaces (`ip netns list`)."""
    return [line.split()[0] for line in run_ip("netns", "list").splitlines() if line.strip()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale(prefix: str = PREFIX) -> list[str]:
    """Delete the namespaces ``<prefix><pid>-*`` whose creating process is gone; returns their names.
    Deleting a namespace deletes its veth ends and bridge with it."""
    pattern = re.compile(rf"^{re.escape(prefix)}(\d+)-")
    removed = []
    for name in list_namespaces():
        m = pattern.match(name)
        if m and not _alive(int(m.group(1))):
            run_ip("netns", "delete", name)
            removed.append(name)
    return removed


class Lan:
    """Host namespaces joined by veth pairs on one bridge, with addresses ``SUBNET.1``, ``.2``, ...

    Parameters
    ----------
    hosts : list of str
        Short host labels (letters, digits, '-'), e.g. ``["plant", "learner", "logger"]``.
    subnet : str
        First three octets of the private /24.

    Use as a context manager (``with Lan([...]) as lan:``): ``create()`` on entry, ``remove()`` on exit,
    also when the body raises.
    """

    def __init__(self, hosts: list[str], subnet: str = SUBNET, prefix: str = PREFIX):
        if not hosts or len(set(hosts)) != len(hosts):
            raise ValueError(f"hosts must be distinct labels, got {hosts!r}")
        for h in hosts:
            if not re.fullmatch(r"[a-z0-9-]{1,20}", h):
                raise ValueError(f"host label {h!r} must be 1-20 characters of a-z, 0-9, '-'")
        self.hosts = list(hosts)
        self.subnet = subnet
        self.base = f"{prefix}{os.getpid()}"
        self.switch = f"{self.base}-switch"
        self.created: list[str] = []

    def namespace(self, host: str) -> str:
        """The network namespace of ``host``."""
        return f"{self.base}-{host}"

    def address(self, host: str) -> str:
        """IPv4 address of ``host`` on the private LAN."""
        return f"{self.subnet}.{self.hosts.index(host) + 1}"

    def prefix_command(self, host: str) -> list[str]:
        """argv prefix that runs a command inside ``host``'s namespace."""
        return ["ip", "netns", "exec", self.namespace(host)]

    def _add_namespace(self, name: str) -> None:
        run_ip("netns", "add", name)
        self.created.append(name)
        run_ip("-n", name, "link", "set", "lo", "up")

    def create(self) -> Lan:
        """Make the switch namespace with bridge ``br0`` (multicast snooping off: discovery multicast is
        flooded to every port) and one namespace per host with ``eth0`` on the bridge, an address and a
        multicast route (Fast DDS sets the outgoing interface of its multicast sockets itself, so
        discovery also works without it; a real host has a default route that serves the same).
        Anything made before a failure is removed again."""
        try:
            self._add_namespace(self.switch)
            run_ip("-n", self.switch, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
            run_ip("-n", self.switch, "link", "set", "br0", "up")
            for i, host in enumerate(self.hosts):
                ns = self.namespace(host)
                self._add_namespace(ns)
                port = f"p{i}"
                run_ip("-n", self.switch, "link", "add", port, "type", "veth", "peer", "name", "eth0", "netns", ns)
                run_ip("-n", self.switch, "link", "set", port, "master", "br0", "up")
                run_ip("-n", ns, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
                run_ip("-n", ns, "link", "set", "eth0", "up")
                run_ip("-n", ns, "route", "add", MULTICAST, "dev", "eth0")
        except Exception:
            self.remove()
            raise
        return self

    def counters(self, host: str) -> dict[str, int]:
        """Packet and byte counters of ``host``'s eth0 (`ip -s link`): rx/tx packets and bytes."""
        info = json.loads(run_ip("-n", self.namespace(host), "-s", "-j", "link", "show", "eth0"))[0]
        stats = info["stats64"]
        return {"rx_packets": stats["rx"]["packets"], "rx_bytes": stats["rx"]["bytes"],
                "tx_packets": stats["tx"]["packets"], "tx_bytes": stats["tx"]["bytes"]}

    def remove(self) -> None:
        """Delete every namespace made here (their veths and the bridge go with them)."""
        errors = []
        present = set(list_namespaces())
        for name in reversed(self.created):
            if name in present:
                try:
                    run_ip("netns", "delete", name)
                except NetnsError as exc:
                    errors.append(str(exc))
        self.created.clear()
        if errors:
            raise NetnsError("; ".join(errors))

    def __enter__(self) -> Lan:
        return self.create()

    def __exit__(self, *exc) -> None:
        self.remove()


UDP_ONLY_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- every participant: UDPv4 only (no shared-memory transport), written by tests/ros_support/netns.py -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_only</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="udp_only_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>udp_only</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def udp_only_env(env: dict, directory) -> dict:
    """``env`` plus a Fast DDS default profile without shared memory, written to ``directory``: set under
    both names (FASTRTPS_ for Fast DDS 2 / Jazzy, FASTDDS_ for Fast DDS 3 / Kilted). It takes effect with
    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (rmw_fastrtps replaces the transports for LOCALHOST)."""
    path = pathlib.Path(directory) / "fastdds_udp_only.xml"
    path.write_text(UDP_ONLY_PROFILE)
    out = dict(env)
    out["FASTRTPS_DEFAULT_PROFILES_FILE"] = out["FASTDDS_DEFAULT_PROFILES_FILE"] = str(path)
    return out


