"""`./ilc run NODE` behaves like `ros2 run`: Ctrl-C and SIGTERM reach the node, whose own
shutdown completes (the trial logger finalises its bag), and nothing is left running.

Real processes on a private ROS_DOMAIN_ID: `./ilc run trial_logger` records a lag plant that
keeps publishing while the logger stops (so the logger's drain takes longer than an impatient
parent would wait).
"""

from __future__ import annotations

import os
import pathlib
import signal
import time

import pytest
from test_cli_log import rosbags_messages

from ilc_nodes import bag as bagmod

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]
ILC = pathlib.Path(__file__).resolve().parents[1] / "ilc"


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.1)


def process_group(pgid: int) -> dict[int, str]:
    """Live (non-zombie) processes of a process group: pid -> command line."""
    out = {}
    for d in pathlib.Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmdline = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # exited meanwhile
            continue
        state, _ppid, pgrp = stat.rsplit(")", 1)[1].split()[:3]
        if int(pgrp) == pgid and state != "Z":
            out[int(d.name)] = cmdline
    return out


def alive(pid: int) -> bool:
    try:
        return pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def logged_trials(directory) -> list[int]:
    from rclpy.serialization import deserialize_message

    from ilc_msgs.msg import Trial

    return [deserialize_message(m.data, Trial).trial
            for m in bagmod.read_bag(directory).messages if m.msgtype == "ilc_msgs/msg/Trial"]


@pytest.fixture
def logging_run(procs, tmp_path):
    """`./ilc run trial_logger` recording a plant that publishes a trial every 0.05 s; yields
    (the ./ilc process, bag directory, the trial_logger's pid) once 5 trials are on disk."""
    from ilc_nodes.graph import node_command, ros_args

    out = tmp_path / "bag"
    log = open(tmp_path / "logger.log", "w")
    logger = procs.start([str(ILC), "run", "trial_logger", "--ros-args", "-p",
                          f"output:={out}", "-p", "flush_period:=0.2", "-p", "topics:=['/lag/trial']"], stdout=log)
    log.close()
    procs.start(node_command("plant") + ros_args("/lag", {"plant": "lag", "trial_period": 0.05,
                                                          "wait_for_subscribers": 1, "feedforward_timeout": 0.02}),
                stdout=open(os.devnull, "w"))
    wait_for(lambda: bagmod.mcap_path(out).exists() and len(logged_trials(out)) >= 5, 60, "5 trials in the bag")
    node = node_command("trial_logger")[-1]  # the node's executable (or entry point), not `ilc run trial_logger`
    [node_pid] = [pid for pid, cmd in process_group(logger.pid).items() if node in cmd]
    try:
        yield logger, out, node_pid
    finally:
        try:  # whatever outlived `./ilc run` (an orphaned node) ends with the test
            os.killpg(logger.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def assert_complete_bag(directory, logger_log: pathlib.Path):
    assert "finalised" in logger_log.read_text()
    result = bagmod.read_bag(directory)
    assert result.complete and not result.error  # the project's reader: summary and footer present
    strict = rosbags_messages(directory)  # rosbags refuses a bag without footer
    assert len(strict) == len(result.messages)
    trials = [m.trial for _, m in strict]
    assert trials == list(range(len(trials))) and len(trials) >= 5  # none dropped, none twice


def test_ctrl_c_lets_the_logger_finalise_its_bag(procs, logging_run, tmp_path):
    logger, out, node_pid = logging_run
    code = procs.stop(logger, signal.SIGINT)  # Ctrl-C: SIGINT to the foreground process group
    assert code == 0, (tmp_path / "logger.log").read_text()
    assert not process_group(logger.pid) and not alive(node_pid)
    assert_complete_bag(out, tmp_path / "logger.log")


def test_sigterm_to_ilc_run_stops_the_node_without_orphan(logging_run, tmp_path):
    logger, out, node_pid = logging_run
    os.kill(logger.pid, signal.SIGTERM)  # to the `./ilc run` process only, as a supervisor sends it
    assert logger.wait(15) == 0, (tmp_path / "logger.log").read_text()
    wait_for(lambda: not process_group(logger.pid), 5, "no process of `./ilc run` left")
    assert not alive(node_pid)
    assert_complete_bag(out, tmp_path / "logger.log")


@pytest.mark.parametrize("domain", [None, "17"])
def test_a_node_run_by_the_user_keeps_the_users_domain(monkeypatch, domain):
    from ilc_nodes.cli.run import user_env

    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    if domain is None:
        monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    else:
        monkeypatch.setenv("ROS_DOMAIN_ID", domain)
    env = user_env()
    assert env.get("ROS_DOMAIN_ID") == domain  # unset stays unset (= domain 0, as under `ros2 run`)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
