"""A per-trial log line without rclpy's per-call source lookup.

rclpy's ``logger.info`` finds its caller on every call with ``inspect.getframeinfo`` and
``os.path.realpath`` (about 0.4 ms in a bare process and 1.1 ms in the learner, of a printhead trial's
~3 ms there; bench/bench_ros.py ``breakdown``). :func:`info` hands the line to the same rcutils
sinks (console, log file, /rosout) through rclpy's own binding, naming the caller's function, file
and line as rclpy does, and falls back to ``logger.info`` where that binding is missing.
"""

from __future__ import annotations

import sys

from rclpy.logging import LoggingSeverity

try:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    _log = _rclpy.rclpy_logging_rcutils_log
except (ImportError, AttributeError):  # another rclpy layout: the public, slower call
    _log = None


def info(logger, message: str) -> None:
    """Log ``message`` at INFO on ``logger`` (an rclpy logger), if that level is enabled."""
    if _log is None:
        logger.info(message)
        return
    if not logger.is_enabled_for(LoggingSeverity.INFO):
        return
    caller = sys._getframe(1)
    _log(LoggingSeverity.INFO, logger.name, message, caller.f_code.co_name, caller.f_code.co_filename,
         caller.f_lineno)
