"""`ilc demo`, `ilc run` and `ilc log replay` as a user runs them (real processes, private domain)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


def ilc(args, env, timeout=90):
    return subprocess.run([sys.executable, "-m", "ilc_nodes.cli.main", *args], env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_demo_lag_prints_trials_stops_cleanly_and_leaves_log(ros_env, tmp_path):
    from sim_plants.experiment import run_experiment

    log = tmp_path / "demo"
    p = ilc(["demo", "--plant", "lag", "--trials", "6", "--log", str(log)], ros_env)
    assert p.returncode == 0, p.stdout + p.stderr
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("trial")]
    assert len(lines) == 6 and lines[0].split()[:2] == ["trial", "0"] and "NRMSE" in lines[0] and "update" in lines[0]
    offline = run_experiment("lag", "ptype", 6)["trials"]
    assert [float(ln.split()[3]) for ln in lines] == pytest.approx([o["nrmse"] for o in offline], rel=1e-4)
    assert (log / "bag" / "metadata.yaml").is_file() and (log / "learner_lag.npz").is_file()
    assert "finalised" in (log / "processes" / "trial_logger.log").read_text()
    p = ilc(["log", "info", str(log / "bag"), "--json"], ros_env)
    info = json.loads(p.stdout)
    assert info["complete"] and len(info["plants"][0]["trials"]) == 6


def test_demo_rejects_unknown_plant_and_law(ros_env, tmp_path):
    p = ilc(["demo", "--plant", "nope", "--log", str(tmp_path / "x")], ros_env)
    assert p.returncode == 2 and "plant 'nope' is not available" in p.stderr
    p = ilc(["demo", "--plant", "lag", "--law", "ililc", "--log", str(tmp_path / "y")], ros_env)
    assert p.returncode == 2 and "law 'ililc' is not available for plant 'lag'" in p.stderr


def test_run_starts_a_node_with_ros_args(ros_env, procs, tmp_path):
    p = ilc(["run", "no_such_node"], ros_env)
    assert p.returncode == 2 and "unknown node" in p.stderr
    out = open(tmp_path / "run.log", "w")
    node = procs.start([sys.executable, "-m", "ilc_nodes.cli.main", "run", "plant", "--ros-args", "-p",
                        "plant:=lag", "-p", "n_trials:=1", "-r", "__ns:=/runtest"], stdout=out)
    deadline = time.monotonic() + 30
    while "plant lag: N=200" not in (tmp_path / "run.log").read_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "[runtest.plant]" in (tmp_path / "run.log").read_text()
    assert procs.stop(node) in (0, 130)


def test_replay_republishes_a_log(ros_env, procs, monkeypatch, tmp_path):
    from ilc_topics.qos import TRIAL_QOS
    from ilc_topics.validation import to_array
    from rclpy.serialization import serialize_message

    from ilc_msgs.msg import Trial
    from ilc_nodes.bag import BagWriter
    from ilc_nodes.monitor import Monitor

    w = BagWriter(tmp_path / "bag")
    cid = w.add_topic("/lag/trial", "ilc_msgs/msg/Trial")
    for k in range(5):
        m = Trial()
        m.plant, m.trial, m.input = "lag", k, to_array(np.full(20, float(k)))
        w.write(cid, serialize_message(m), 10**9 + k * 10**8)  # recorded 0.1 s apart
    w.close()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    mon = Monitor(int(ros_env["ROS_DOMAIN_ID"]), "replay_monitor")
    try:
        mon.subscribe("/again/lag/trial", Trial, TRIAL_QOS)
        env = dict(ros_env)
        p = procs.start([sys.executable, "-m", "ilc_nodes.cli.main", "log", "replay", str(tmp_path / "bag"),
                         "--rate", "2", "--prefix", "/again", "--wait-for-subscribers", "1"],
                        env=env, stdout=open(os.devnull, "w"))
        mon.wait_for(lambda: len(mon.messages("/again/lag/trial")) == 5, 30, "5 replayed trials")
        got = mon.messages("/again/lag/trial")
        assert [m.trial for m in got] == list(range(5))
        assert list(got[3].input) == [3.0] * 20
        t = [t for t, _ in mon.records["/again/lag/trial"]]
        assert t[-1] - t[0] == pytest.approx(0.2, abs=0.15)  # 0.4 s recorded at rate 2
        p.wait(20)
        assert p.returncode == 0
    finally:
        mon.close()


def test_demo_sigterm_stops_every_node_and_finalises_the_bag(ros_env, tmp_path):
    import signal

    log = tmp_path / "demo"
    p = subprocess.Popen([sys.executable, "-m", "ilc_nodes.cli.main", "demo", "--plant", "lag", "--trials", "100000",
                          "--log", str(log)], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    first = [p.stdout.readline() for _ in range(3)]  # the demo line, trials 0 and 1
    assert first[-1].startswith("trial"), first
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2 and "Traceback" not in err, err
    assert "demo: stopped" in out and "terminated (SIGTERM)" in err
    assert "finalised" in (log / "processes" / "trial_logger.log").read_text()
    info = json.loads(ilc(["log", "info", str(log / "bag"), "--json"], ros_env).stdout)
    assert info["complete"] and len(info["plants"][0]["trials"]) > 0


def test_demo_reports_the_failing_node_s_own_error(ros_env, tmp_path):
    log = tmp_path / "demo"
    log.mkdir()
    (log / "learner_lag.npz").write_bytes(b"not a state file")  # the learner refuses it at start-up
    p = ilc(["demo", "--plant", "lag", "--trials", "3", "--log", str(log), "--timeout", "60"], ros_env)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert "learner lag exited with status 1" in p.stderr, p.stderr
    assert "learner_lag.npz" in p.stderr.split("learner lag exited with status 1", 1)[1]  # its own message
