"""ilc_topics.log_line: the learner's per-trial line reaches rcutils' sinks like rclpy's own call.

A real in-process node (the monitor) logs through ``log_line.info`` and reads its own /rosout back:
level, logger name, text, and the caller's function, file and line, as ``logger.info`` gives them.
"""

from __future__ import annotations

import sys

import pytest
from rclpy.logging import LoggingSeverity

from ilc_topics import log_line

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


def rosout(monitor):
    from rcl_interfaces.msg import Log
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    monitor.subscribe("/rosout", Log, qos)
    return lambda: [m for m in monitor.messages("/rosout") if m.name == monitor.node.get_logger().name]


def test_info_line_on_rosout_names_the_caller_like_rclpy(monitor):
    lines = rosout(monitor)
    logger = monitor.node.get_logger()
    logger.info("through rclpy")
    line = sys._getframe().f_lineno + 1
    log_line.info(logger, "through log_line")
    monitor.wait_for(lambda: len(lines()) == 2, 20, "both lines on /rosout")
    ours, theirs = (next(m for m in lines() if m.msg == text) for text in ("through log_line", "through rclpy"))
    assert ours.level == theirs.level == int(LoggingSeverity.INFO)
    assert ours.function == theirs.function == "test_info_line_on_rosout_names_the_caller_like_rclpy"
    assert ours.file == theirs.file == __file__
    assert ours.line == line and theirs.line == line - 2


def test_no_line_below_the_logger_level(monitor):
    lines = rosout(monitor)
    logger = monitor.node.get_logger()
    logger.set_level(LoggingSeverity.WARN)
    try:
        log_line.info(logger, "hidden")
        logger.warning("shown")
        monitor.wait_for(lambda: any(m.msg == "shown" for m in lines()), 20, "the warning on /rosout")
        assert [m.msg for m in lines()] == ["shown"]
    finally:
        logger.set_level(LoggingSeverity.INFO)
