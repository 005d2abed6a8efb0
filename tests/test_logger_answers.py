"""What the trial logger waits for at a stop (ilc_nodes.answers): the trial index read from CDR bytes, and
the Feedforward / LearningStatus answers a recorded Trial is still owed.

The live case (a stalled logger stopped before Fast DDS's heartbeat resends what it lost) is
tests/test_logger_completeness.py::test_a_stalled_logger_loses_no_trial.
"""

from __future__ import annotations

import pathlib
import signal
import struct
import subprocess
import time

import pytest
from conftest import wait_for
from rclpy.serialization import serialize_message

from ilc_nodes.answers import FEEDFORWARD, STATUS, TRIAL, WINDOW, Answers, trial_index
from ilc_nodes.bag import read_bag
from ilc_nodes.graph import node_command, ros_args


def cdr(frame_id: str, plant: str, trial: int, little: bool = True) -> bytes:
    """The first fields of an ilc_msgs message in CDR, by hand: header (stamp 3 s 4 ns, frame_id), plant, trial."""
    order = "<" if little else ">"
    body = bytearray(struct.pack(order + "iI", 3, 4))
    for text in (frame_id, plant):
        body += b"\0" * (-len(body) % 4)
        raw = text.encode() + b"\0"
        body += struct.pack(order + "I", len(raw)) + raw
    body += b"\0" * (-len(body) % 8)
    body += struct.pack(order + "q", trial)
    return bytes([0, 1 if little else 0, 0, 0]) + bytes(body)


@pytest.mark.parametrize("plant", ["", "a", "abc", "abcd", "murd-x"])
@pytest.mark.parametrize("frame_id", ["", "map"])
def test_trial_index_reads_every_message_type_as_rclpy_serialises_it(plant, frame_id):
    from ilc_msgs.msg import Feedforward, LearningStatus, Trial

    for cls in (Trial, Feedforward, LearningStatus):
        msg = cls(plant=plant, trial=2**40 + 7)
        msg.header.frame_id = frame_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 4
        assert trial_index(serialize_message(msg)) == 2**40 + 7
    assert trial_index(cdr(frame_id, plant, 2**40 + 7)) == 2**40 + 7  # the hand-made CDR of the tests below


def test_trial_index_reads_big_endian_cdr_and_refuses_what_is_not_cdr():
    assert trial_index(cdr("f", "lag", -1, little=False)) == -1
    assert trial_index(cdr("f", "lag", 12345, little=False)) == 12345
    with pytest.raises(ValueError, match="encapsulation"):
        trial_index(b"\x07\x01\0\0" + bytes(32))


def test_owed_answers_are_the_recorded_trials_without_their_status_and_next_feedforward():
    answers = Answers()
    for k in range(5):
        answers.record("/lag/trial", TRIAL, cdr("", "lag", k))
    for k in (0, 1):
        answers.record("/lag/learning_status", STATUS, cdr("", "lag", k))
    for k in (0, 1, 2):  # Feedforward k + 1 answers trial k; 0 is the initial input
        answers.record("/lag/feedforward", FEEDFORWARD, cdr("", "lag", k))
    answers.record("/lag/learning_status", STATUS, b"not cdr")  # ignored, nothing to wait for
    answering = {("/lag", STATUS), ("/lag", FEEDFORWARD)}
    assert answers.owed(answering) == {("/lag", STATUS): [2, 3, 4], ("/lag", FEEDFORWARD): [3, 4, 5]}
    # no publisher matched on a topic: nothing is owed on it
    assert answers.owed({("/lag", STATUS)}) == {("/lag", STATUS): [2, 3, 4]}
    assert answers.owed(set()) == {}
    for k in range(2, 5):
        answers.record("/lag/learning_status", STATUS, cdr("", "lag", k))
        answers.record("/lag/feedforward", FEEDFORWARD, cdr("", "lag", k + 1))
    assert answers.owed(answering) == {}


def test_answers_are_owed_per_namespace_and_a_late_logger_owes_nothing_for_history_it_has():
    answers = Answers()
    answers.record("/murd/x/trial", TRIAL, cdr("", "murd-x", 7))
    answers.record("/murd/y/learning_status", STATUS, cdr("", "murd-y", 7))  # another channel's answer
    assert answers.owed({("/murd/x", STATUS), ("/murd/y", STATUS)}) == {("/murd/x", STATUS): [7]}
    # a logger that joined late: trials 40 .. 49 (the writer's history), every status (a deeper history)
    late = Answers()
    for k in range(40, 50):
        late.record("/lag/trial", TRIAL, cdr("", "lag", k))
    for k in range(50):
        late.record("/lag/learning_status", STATUS, cdr("", "lag", k))
    assert late.owed({("/lag", STATUS)}) == {}


def test_a_long_run_keeps_the_newest_window_of_indices_and_owes_only_among_them():
    answers = Answers()
    trials = 3 * WINDOW
    for k in range(trials):
        answers.record("/lag/trial", TRIAL, cdr("", "lag", k))
        if k not in (5, trials - 3):  # an old status and a recent one never come
            answers.record("/lag/learning_status", STATUS, cdr("", "lag", k))
    assert all(len(indices) < 2 * WINDOW for indices in answers.seen.values())  # bounded, however long the run
    assert answers.owed({("/lag", STATUS)}) == {("/lag", STATUS): [trials - 3]}  # trial 5 is past the window
    # a late logger: every status from trial 0 (a deep history), Trials from 1000 only; at 2 WINDOW statuses
    # their set is cut back first, and the Trials it no longer answers are past the window too: nothing is owed
    late = Answers()
    for k in range(2 * WINDOW):
        late.record("/lag/learning_status", STATUS, cdr("", "lag", k))
        if k >= 1000:
            late.record("/lag/trial", TRIAL, cdr("", "lag", k))
    assert len(late.seen[("/lag", STATUS)]) == WINDOW and len(late.seen[("/lag", TRIAL)]) > WINDOW
    assert late.owed({("/lag", STATUS)}) == {}


PEERS = pathlib.Path(__file__).resolve().parent / "ros_support" / "peers.py"
NS = "/late"


def start_logger_and_peer(procs, ros_env, tmp_path, answer_timeout: float):
    logger_log = tmp_path / "logger.log"
    with open(logger_log, "w") as out:
        logger = procs.start(node_command("trial_logger") + ros_args("", {
            "output": str(tmp_path / "bag"), "topics": [f"{NS}/trial", f"{NS}/learning_status"],
            "answer_timeout": answer_timeout}), stdout=out)
    peer = procs.python(str(PEERS), "late-status", "--ros-args", "-r", f"__ns:={NS}", stdin=subprocess.PIPE)
    assert peer.stdout.readline().strip() == "trial 0 published"
    wait_for(lambda: logged(tmp_path / "bag") >= 1, what="Trial 0 in the bag (flushed every 1 s)")
    return logger, peer, logger_log


def logged(bag: pathlib.Path) -> int:
    """Messages in the bag so far (it is flushed chunk by chunk while the logger runs)."""
    return len(read_bag(bag).messages) if list(bag.glob("*.mcap")) else 0


@pytest.mark.ros
def test_a_stop_waits_for_the_status_of_a_recorded_trial_and_records_it(procs, ros_env, tmp_path):
    logger, peer, logger_log = start_logger_and_peer(procs, ros_env, tmp_path, answer_timeout=10.0)
    logger.send_signal(signal.SIGINT)
    time.sleep(1.0)  # the stop has begun: the logger waits for LearningStatus 0
    assert logger.poll() is None, logger_log.read_text()
    peer.stdin.write("go\n")
    peer.stdin.flush()
    assert logger.wait(20) == 0, logger_log.read_text()
    types = [m.msgtype for m in read_bag(tmp_path / "bag").messages]
    assert sorted(types) == ["ilc_msgs/msg/LearningStatus", "ilc_msgs/msg/Trial"], types
    text = logger_log.read_text()
    assert "stop: waiting up to 10 s for 1 answer(s)" in text and "stop: every answer recorded after" in text, text


@pytest.mark.ros
def test_a_stop_gives_up_on_a_missing_status_after_answer_timeout_and_says_which(procs, ros_env, tmp_path):
    logger, peer, logger_log = start_logger_and_peer(procs, ros_env, tmp_path, answer_timeout=1.5)
    t0 = time.monotonic()
    logger.send_signal(signal.SIGINT)
    assert logger.wait(20) == 0, logger_log.read_text()
    assert time.monotonic() - t0 >= 1.5
    assert [m.msgtype for m in read_bag(tmp_path / "bag").messages] == ["ilc_msgs/msg/Trial"]
    text = logger_log.read_text()
    assert "still not recorded: 1 LearningStatus of /late (trial 0 .. 0)" in text, text
