"""Shared fixtures: a private ROS 2 environment per test and process clean-up."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# `make test ROS_DISTRO=kilted` passes its command-line variables to every nested make through
# MAKEFLAGS; a test that runs make (or a script that does) must see what a user's shell sees.
for _name in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEOVERRIDES"):
    os.environ.pop(_name, None)

# Kilted's Fast DDS 3 discovery server did not serve the multi-host graphs (no trial within 90 s, 2 of 2 runs on
# 2026-12-23) while Jazzy's Fast DDS 2.14 does; Kilted reaches end of life on 2026-12-31, so the
# discovery-server set-up is supported on Jazzy only (docs/nodes.md, "Several hosts").
JAZZY_DISCOVERY_SERVER = pytest.mark.skipif(os.environ.get("ROS_DISTRO") == "kilted",
                                            reason="discovery server: Jazzy only (Fast DDS 3 on Kilted, end of life)")


@pytest.fixture(scope="session", autouse=True)
def pulse_cache_dir(tmp_path_factory):
    """Pulse designs of the whole run are cached in a temporary directory, never in the user's
    ~/.cache (child processes inherit it through the environment)."""
    old = os.environ.get("ILC_CACHE_DIR")
    os.environ["ILC_CACHE_DIR"] = str(tmp_path_factory.mktemp("pulse-cache"))
    yield os.environ["ILC_CACHE_DIR"]
    if old is None:
        os.environ.pop("ILC_CACHE_DIR", None)
    else:
        os.environ["ILC_CACHE_DIR"] = old


@pytest.fixture
def ros_env(tmp_path):
    """Environment for child ROS processes: random ROS_DOMAIN_ID, localhost-only discovery,
    ROS logs under tmp_path."""
    env = dict(os.environ)
    from ilc_nodes.graph import free_domain_id

    env["ROS_DOMAIN_ID"] = str(free_domain_id())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Processes:
    """Starts child processes in their own process groups and always ends them."""

    def __init__(self, env):
        self.env = env
        self.procs: list[subprocess.Popen] = []

    def start(self, args, **kw) -> subprocess.Popen:
        kw.setdefault("stdout", subprocess.PIPE)
        kw.setdefault("stderr", subprocess.STDOUT)
        kw.setdefault("text", True)
        p = subprocess.Popen(args, env=kw.pop("env", self.env), start_new_session=True, **kw)
        self.procs.append(p)
        return p

    def python(self, *args, **kw) -> subprocess.Popen:
        return self.start([sys.executable, *args], **kw)

    def stop(self, p: subprocess.Popen, sig=signal.SIGINT, timeout=10.0) -> int:
        from ilc_nodes.graph import stop_process

        return stop_process(p, sig, timeout)

    def stop_all(self):
        for p in reversed(self.procs):
            self.stop(p, timeout=5.0)


@pytest.fixture
def procs(ros_env):
    ps = Processes(ros_env)
    yield ps
    ps.stop_all()


@pytest.fixture
def monitor(ros_env, monkeypatch, tmp_path):
    """An in-process rclpy node on the test's ROS_DOMAIN_ID that records what it subscribes to."""
    from ilc_nodes.monitor import Monitor

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    m = Monitor(int(ros_env["ROS_DOMAIN_ID"]), "test_monitor")
    yield m
    m.close()


def wait_for(predicate, timeout=20.0, interval=0.05, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
