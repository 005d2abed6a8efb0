"""Trial logger and replay hardening (issue 13 items 9, 10, 14): a full disk and bad parameters.

Disk full is real: a 2 MiB tmpfs mounted by the test (needs root, as CI runs; the test fails,
never skips, when it cannot mount). The bag written up to the failure must read back exactly
as its metadata.yaml says, and reindex to a complete bag once copied to a disk with room.
"""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import time

import numpy as np
import pytest
import yaml
from ilc_topics.validation import to_array
from rclpy.serialization import deserialize_message, serialize_message

from ilc_nodes import bag as bagmod
from ilc_nodes.graph import node_command, ros_args

TOPIC = "/full/trial"


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs: the disk that fills up."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if res.returncode:
        raise RuntimeError(f"cannot mount a 2 MiB tmpfs at {mnt} (the disk-full tests need root): {res.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=True)


def trial_bytes(k: int, n: int = 10_000) -> bytes:
    from ilc_msgs.msg import Trial

    m = Trial()
    m.plant, m.trial, m.feedforward_trial, m.sample_time = "full", k, k, 1e-3
    rng = np.random.default_rng(k)  # incompressible: the disk fills after a known number of trials
    m.reference, m.input, m.output = (to_array(rng.standard_normal(n)) for _ in range(3))
    return serialize_message(m)


def trials_in(directory) -> list[int]:
    from ilc_msgs.msg import Trial

    return [deserialize_message(m.data, Trial).trial for m in bagmod.read_bag(directory).messages]


def metadata_count(directory) -> int:
    info = yaml.safe_load((pathlib.Path(directory) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == sum(t["message_count"] for t in info["topics_with_message_count"])
    return info["message_count"]


def assert_consistent_then_reindexable(bag_dir, tmp_path) -> int:
    """The cut-back bag reads as its metadata.yaml says; copied to a disk with room it reindexes."""
    trials = trials_in(bag_dir)
    assert trials == list(range(len(trials))) and len(trials) >= 1
    assert metadata_count(bag_dir) == len(trials)
    assert not list(bag_dir.glob(".*.tmp"))  # no half-written metadata left behind
    copy = tmp_path / "copy"
    shutil.copytree(bag_dir, copy)
    bagmod.reindex(copy)
    result = bagmod.read_bag(copy)
    assert result.complete and [m.data for m in result.messages] == [m.data for m in bagmod.read_bag(bag_dir).messages]
    return len(trials)


def test_bag_writer_on_a_full_disk_stays_consistent(small_disk, tmp_path):
    w = bagmod.BagWriter(small_disk / "bag", compression="none", chunk_size=100_000)
    cid = w.add_topic(TOPIC, "ilc_msgs/msg/Trial")
    written = 0
    with pytest.raises(bagmod.BagWriteError) as err:
        for k in range(40):  # 40 x 240 kB: far more than 2 MiB
            w.write(cid, trial_bytes(k), 10**9 * (k + 1))
            written += 1
            if k % 2:
                w.flush()
    text = str(err.value)
    assert str(w.path) in text and "No space left on device" in text
    w.close()  # after the error: nothing more, and no exception
    w.close()
    kept = assert_consistent_then_reindexable(small_disk / "bag", tmp_path)
    assert w.message_count == kept and err.value.lost == written + 1 - kept  # the failed one is lost too
    with pytest.raises(bagmod.BagWriteError):
        w.write(cid, trial_bytes(99), 0)  # a closed writer refuses, it does not write past the cut


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_logger_on_a_full_disk_reports_and_exits(small_disk, tmp_path, procs, monitor):
    from ilc_topics.qos import TRIAL_QOS

    from ilc_msgs.msg import Trial

    out = small_disk / "bag"
    log = tmp_path / "logger.log"
    with open(log, "w") as fh:  # a queue of 2: a dead writer must not hold the callback
        logger = procs.start(node_command("trial_logger") + ros_args("", {
            "output": str(out), "topics": [TOPIC], "compression": "none", "chunk_size": 100_000,
            "flush_period": 0.05, "queue_size": 2}), stdout=fh)
    pub = monitor.publisher(TOPIC, Trial, TRIAL_QOS)
    monitor.wait_for(lambda: pub.get_subscription_count() > 0, 30, "the logger's subscription")
    k = 0
    deadline = time.monotonic() + 60
    while logger.poll() is None and time.monotonic() < deadline:  # keep publishing after the failure
        pub.publish(trial_bytes(k))
        k += 1
        time.sleep(0.02)
    assert logger.poll() is not None, f"the logger did not stop on a full disk; see {log}"
    assert logger.returncode == 1
    text = log.read_text()
    assert "Traceback" not in text
    error = next(line for line in text.splitlines() if "[ERROR]" in line and "No space left on device" in line)
    assert str(out / "bag_0.mcap") in error and "lost" in error
    assert "closed after a write error" in text and "not written" in text
    kept = assert_consistent_then_reindexable(out, tmp_path)
    assert kept < k


@pytest.mark.ros
def test_logger_on_a_disk_already_full_is_one_line(small_disk, ros_env):
    with open(small_disk / "filler", "wb", buffering=0) as fh, pytest.raises(OSError):
        for _ in range(1000):  # unbuffered: the error comes from a write, nothing is left to flush
            fh.write(b"\0" * 65536)
    res = run_node("trial_logger", {"output": str(small_disk / "bag")}, ros_env)
    assert res.returncode == 1
    assert res.stderr.strip().splitlines() == [f"trial_logger: cannot create bag {small_disk / 'bag' / 'bag_0.mcap'}: "
                                               "No space left on device"], res.stderr


def run_node(node: str, params: dict, env) -> subprocess.CompletedProcess:
    return subprocess.run(node_command(node) + ros_args("", params), env=env, capture_output=True, text=True,
                          timeout=60)


@pytest.mark.ros
@pytest.mark.parametrize("node, params, message", [
    ("trial_logger", {"discovery_period": 0.0}, "parameter discovery_period: 0.0 is out of range (> 0)"),
    ("trial_logger", {"flush_period": -1.0}, "parameter flush_period: -1.0 is out of range (> 0)"),
    ("trial_logger", {"chunk_size": 0}, "parameter chunk_size: 0 is out of range (> 0)"),
    ("trial_logger", {"queue_size": -5}, "parameter queue_size: -5 is out of range (> 0)"),
    ("trial_logger", {"queue_bytes": 0}, "parameter queue_bytes: 0 is out of range (> 0)"),
    ("trial_logger", {"answer_timeout": -1.0}, "parameter answer_timeout: -1.0 is out of range (>= 0)"),
    ("trial_logger", {"compression": "gzip"}, "parameter compression: 'gzip' is not one of 'zstd', 'lz4', 'none'"),
    ("trial_logger", {"chunk_size": "big"}, "parameter chunk_size: expected an integer, got str 'big'"),
    ("trial_logger", {"flush_perod": 1.0}, "unknown parameter flush_perod for node trial_logger"),
    ("replay", {"rate": -1.0}, "parameter rate: -1.0 is out of range (>= 0)"),
    ("replay", {"wait_for_subscribers": -1}, "parameter wait_for_subscribers: -1 is out of range (>= 0)"),
    ("replay", {"step": "yes"}, "parameter step: expected a bool (true/false), got str 'yes'"),
    ("replay", {"rat": 2.0}, "unknown parameter rat for node replay"),
    ("replay", {}, "parameter bag: a bag directory or .mcap file is required"),
])
def test_bad_parameters_are_one_line_errors(node, params, message, ros_env, tmp_path):
    if node == "trial_logger":
        params = {"output": str(tmp_path / "bag"), **params}
    elif "bag" not in params and params:
        params = {"bag": str(tmp_path / "none"), **params}
    res = run_node(node, params, ros_env)
    assert res.returncode == 1
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert lines == [f"{node}: {message}"] or (len(lines) == 1 and lines[0].startswith(f"{node}: {message}")), \
        res.stderr
    assert not (tmp_path / "bag").exists()  # refused before anything was created

