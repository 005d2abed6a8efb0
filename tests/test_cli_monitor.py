"""`ilc monitor` and `ilc learner reset|hold|resume` against a real plant + learner graph."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from ilc_nodes.graph import node_command, ros_args

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

ILC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "ilc")
NS = "/lagmon"


def ilc(ros_env, *args, timeout=60):
    return subprocess.run([ILC, *args], env=ros_env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def graph(procs, tmp_path):
    for node, params in (("plant", {"plant": "lag", "trial_period": 0.15}), ("learner", {"model": "lag"})):
        log = open(tmp_path / f"{node}.log", "w")
        procs.start(node_command(node) + ros_args(NS, params), stdout=log)
        log.close()
    return procs


def json_rows(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def test_monitor_shows_learning_then_hold_and_reset(graph, ros_env, tmp_path):
    out = ilc(ros_env, "monitor", NS, "--count", "6", "--json", "--timeout", "30")
    assert out.returncode == 0, out.stderr
    rows = json_rows(out.stdout)
    assert len(rows) == 6 and [r["trial"] for r in rows] == list(range(rows[0]["trial"], rows[0]["trial"] + 6))
    assert rows[-1]["nrmse"] < rows[0]["nrmse"]  # P-type on lag learns monotonically
    assert {r["state"] for r in rows} <= {"learning", "converged"} and rows[0]["units"]["update_seconds"] == "s"

    held = ilc(ros_env, "learner", "hold", NS)
    assert held.returncode == 0 and "learning held" in held.stdout, held.stderr
    after = json_rows(ilc(ros_env, "monitor", NS, "--count", "120", "--json", "--timeout", "30").stdout)
    assert after[-1]["state"] == "held"

    resumed = ilc(ros_env, "learner", "resume", NS)
    assert resumed.returncode == 0 and "learning resumed" in resumed.stdout
    reset = ilc(ros_env, "learner", "reset", NS)
    assert reset.returncode == 0 and "reset" in reset.stdout

    png = tmp_path / "nrmse.png"
    table = ilc(ros_env, "monitor", NS, "--count", "3", "--plot", str(png), "--timeout", "30")
    assert table.returncode == 0 and table.stdout.splitlines()[0].split()[:2] == ["trial", "NRMSE"]
    assert png.stat().st_size > 5000


def test_learner_command_without_a_learner_is_a_clear_error(ros_env):
    out = ilc(ros_env, "learner", "hold", "/nobody", "--timeout", "1", timeout=30)
    assert out.returncode == 2
    assert "service /nobody/learner/hold not available within 1 s" in out.stderr and "Traceback" not in out.stderr


def test_monitor_timeout_is_a_clear_error(ros_env):
    out = ilc(ros_env, "monitor", "/nobody", "--timeout", "1", timeout=30)
    assert out.returncode == 2 and "no trial on /nobody/learning_status for 1 s" in out.stderr
