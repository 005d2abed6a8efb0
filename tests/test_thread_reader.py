"""ThreadReader (ilc_topics.thread_reader) on a real rclpy context: what ``take`` hands out and when."""

from __future__ import annotations

import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


def test_take_hands_out_one_message_per_subscription_per_call_in_order(ros_env):
    import rclpy
    from ilc_topics.qos import TRIAL_QOS
    from ilc_topics.thread_reader import ThreadReader
    from rclpy.executors import SingleThreadedExecutor

    from ilc_msgs.msg import LearningStatus

    context = rclpy.Context()
    rclpy.init(args=["--ros-args"], context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    try:
        node = rclpy.create_node("reader_test", context=context)
        reader = ThreadReader(node)
        reader.subscribe(LearningStatus, "a", TRIAL_QOS, key="a")
        reader.subscribe(LearningStatus, "b", TRIAL_QOS, key="b")
        pubs = {t: node.create_publisher(LearningStatus, t, TRIAL_QOS) for t in "ab"}
        executor = SingleThreadedExecutor(context=context)  # spins the node: it must leave the messages alone
        executor.add_node(node)
        deadline = time.monotonic() + 20
        while any(p.get_subscription_count() < 1 for p in pubs.values()) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for k in range(3):
            for pub in pubs.values():
                msg = LearningStatus()
                msg.trial = k
                pub.publish(msg)
        for _ in range(5):
            executor.spin_once(timeout_sec=0.05)
        got, calls = {"a": [], "b": []}, 0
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
    finally:
        rclpy.shutdown(context=context)
