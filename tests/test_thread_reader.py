"""ThreadReader (ilc_topics.thread_reader) on a real rclpy context: what ``take`` hands out and when."""

from __future__ import annotations

import contextlib
import threading
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


@contextlib.contextmanager
def reader_node(ros_env, name: str, topics: str):
    """(context, node, reader, publishers): a node in a private rclpy context whose ThreadReader reads the
    LearningStatus topics named by the letters of ``topics`` (keys: the letters), with a matched publisher
    of each."""
    import rclpy
    from ilc_topics.qos import TRIAL_QOS
    from ilc_topics.thread_reader import ThreadReader

    from ilc_msgs.msg import LearningStatus

    context = rclpy.Context()
    rclpy.init(args=["--ros-args"], context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    try:
        node = rclpy.create_node(name, context=context)
        reader = ThreadReader(node)
        for t in topics:
            reader.subscribe(LearningStatus, t, TRIAL_QOS, key=t)
        pubs = {t: node.create_publisher(LearningStatus, t, TRIAL_QOS) for t in topics}
        deadline = time.monotonic() + 20
        while any(p.get_subscription_count() < 1 for p in pubs.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        yield context, node, reader, pubs
    finally:
        rclpy.shutdown(context=context)


def status(trial: int):
    from ilc_msgs.msg import LearningStatus

    msg = LearningStatus()
    msg.trial = trial
    return msg


def test_take_hands_out_one_message_per_subscription_per_call_in_order(ros_env):
    from rclpy.executors import SingleThreadedExecutor

    with reader_node(ros_env, "reader_test", "ab") as (context, node, reader, pubs):
        executor = SingleThreadedExecutor(context=context)  # spins the node: it must leave the messages alone
        executor.add_node(node)
        for k in range(3):
            for pub in pubs.values():
                pub.publish(status(k))
        for _ in range(5):
            executor.spin_once(timeout_sec=0.05)
        got, calls, deadline = {"a": [], "b": []}, 0, time.monotonic() + 20
        while (len(got["a"]) < 3 or len(got["b"]) < 3) and time.monotonic() < deadline:
            taken = reader.take(0.2)
            calls += 1
            keys = [key for key, _, _ in taken]
            assert len(keys) == len(set(keys)), keys  # never two of one subscription in a call
            for key, msg, info in taken:
                got[key].append(msg.trial)
                assert info["received_timestamp"] > 0
        assert got == {"a": [0, 1, 2], "b": [0, 1, 2]}
        assert calls >= 3
        assert reader.take(0.0) == []


def test_a_gathering_take_hands_out_after_the_gather_time_and_leaves_what_came_meanwhile_ready(ros_env):
    with reader_node(ros_env, "gather_test", "a") as (_, _, reader, pubs):
        assert reader.take(0.0) == []
        threading.Timer(0.1, pubs["a"].publish, [status(1)]).start()
        threading.Timer(0.3, pubs["a"].publish, [status(2)]).start()  # within the first take's gather time
        t0 = time.monotonic()
        taken = reader.take(5.0, gather=1.0)
        elapsed = time.monotonic() - t0
        assert [msg.trial for _, msg, _ in taken] == [1]
        assert elapsed >= 1.1  # woken at ~0.1 s, then the 1 s gather
        assert [msg.trial for _, msg, _ in reader.take(0.0)] == [2]  # already there: taken without a wait
        t0 = time.monotonic()
        assert reader.take(0.2, gather=1.0) == []  # a wait that brought nothing: no gather time
        assert time.monotonic() - t0 < 0.9
