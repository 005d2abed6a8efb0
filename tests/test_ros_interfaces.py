"""ilc_msgs over real rclpy + Fast DDS between separate processes (random ROS_DOMAIN_ID)."""

import json
import os

import pytest

PEERS = os.path.join(os.path.dirname(__file__), "ros_support", "peers.py")
pytestmark = pytest.mark.ros


def test_trial_and_feedforward_arrive_intact(procs):
    procs.python(PEERS, "answerer")
    asker = procs.python(PEERS, "asker", "3", "1000")
    out, _ = asker.communicate(timeout=60)
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert [r["trial"] for r in rows] == [1, 2, 3], out
    for j, row in enumerate(rows):
        assert row["plant"] == "peer" and row["law"] == "echo" and row["n"] == 1000
        # input + (reference - output) = 0.5 j + 1, sample by sample
        assert row["input"] == [0.5 * j + 1.0] * 1000


def test_design_pulse_service_round_trip(procs):
    procs.python(PEERS, "pulse-server")
    client = procs.python(PEERS, "pulse-client", "64")
    out, _ = client.communicate(timeout=60)
    resp = json.loads(out.strip().splitlines()[-1])
    assert resp["success"] is True and resp["message"] == "placeholder for method robust-pdlf"
    assert resp["waveform"] == [2.0 * 0.1 * i for i in range(64)]
    assert resp["sample_time"] == 0.25e-6
    assert resp["vertex_costs"] == [0.0, 1.0, 2.0, 3.0]


def test_processes_use_a_private_domain_on_localhost(ros_env):
    assert 1 <= int(ros_env["ROS_DOMAIN_ID"]) <= 232  # the Fast DDS range on Linux
    assert ros_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
