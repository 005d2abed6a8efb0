"""Topic names and QoS profiles of the trial-to-trial contract (one place; docs/your_machine.md),
AckWindow, which keeps a keep-last publisher from dropping what a subscriber has not acknowledged, and
deliver, with which a node's clean stop waits until its subscribers have what it published.

Topics are relative, so one namespace per plant channel composes (/printhead, /murd/x, ...).
"""

from __future__ import annotations

import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

TRIAL_TOPIC = "trial"
FEEDFORWARD_TOPIC = "feedforward"
STATUS_TOPIC = "learning_status"

# Trial: reliable, keep-last 10; transient-local so that a restarted learner gets the trials it missed.
TRIAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Feedforward: reliable, transient-local, keep-last TRIAL depth + 2. The plant's AckWindow on its Trial
# writer keeps the learner (one feedforward per trial) from running further ahead of a lagging logger than
# that, so no feedforward is overwritten before the logger has it; a restarted plant gets the recent ones
# and resynchronises with the highest index (sim_plants.nodes.plant_node).
FEEDFORWARD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=TRIAL_QOS.depth + 2,
                             reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# What a plant subscribes with: as deep, so that a burst of feedforward (a restart) is not collapsed.
FEEDFORWARD_SUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=FEEDFORWARD_QOS.depth,
                                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# LearningStatus, as monitors read it: reliable, transient-local, keep-last 100, so that a monitor that
# joins late (or discovers the topic after the first trials) still gets the recent history.
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
# What the learner publishes LearningStatus with: its last 1000 (~150 B each), so that the trial logger
# (a keep-all reader) matched late still gets every status of a fast start: at 300 trials/s a match
# 0.4 s after the first trial had cost the first 22 with depth 100 (tests/test_logger_completeness.py).
STATUS_WRITER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)


class AckWindow:
    """Keeps a reliable keep-last publisher from overwriting a sample a matched reader has not acknowledged.

    A keep-last writer drops its oldest sample when ``depth`` newer ones follow, acknowledged or not:
    the reader that lacks it has lost it (a lagging logger; or a reader this writer matched before the
    reader matched the writer back, which drops what it gets meanwhile and then recovers only the
    history). Called before each publish, ``wait`` lets up to ``depth`` samples go out unacknowledged
    without delay, then waits (at most ``timeout``) until every matched reader acknowledged them all.
    A reader that does not acknowledge in time (e.g. killed, not yet timed out by DDS) is warned about
    once, and the window stays open until every reader has caught up again.

    Parameters
    ----------
    publisher : rclpy.publisher.Publisher
        Reliable publisher whose QoS history depth is ``depth``.
    depth : int
        The publisher's keep-last depth [samples].
    timeout : float
        Longest wait for acknowledgements before publishing anyway [s].
    logger : rclpy logger
        Where the warning goes.
    """

    POLL = 0.05  # [s] how often a wait looks at ``running``

    def __init__(self, publisher, depth: int, timeout: float, logger):
        self.publisher, self.depth, self.timeout, self.logger = publisher, int(depth), float(timeout), logger
        self.unacked = 0  # samples published since every reader last had them all
        self.closed = True  # False after a reader failed to acknowledge in time
        self.waits = 0  # how often a publish had to wait

    def wait(self, what: str, running=lambda: True) -> None:
        """Return when the next sample (``what``, for the warning) may be published without a loss."""
        from rclpy.duration import Duration

        if self.publisher.wait_for_all_acked(Duration()):
            self.unacked, self.closed = 0, True
        elif self.closed and self.unacked >= self.depth:
            self.waits += 1
            deadline = time.monotonic() + self.timeout
            while not self.publisher.wait_for_all_acked(Duration(seconds=self.POLL)):
                if not running():
                    return
                if time.monotonic() >= deadline:
                    self.closed = False
                    self.logger.warning(
                        f"{what}: a subscriber of {self.publisher.topic_name} has not acknowledged the last "
                        f"{self.unacked} message(s) within {self.timeout:g} s; publishing without waiting for "
                        "it until every subscriber has caught up (it may lose messages)")
                    break
            else:
                self.unacked = 0
        self.unacked += 1


STOP_DELIVERY_TIMEOUT = 5.0  # [s] how long a clean stop waits for the readers' acknowledgements


def deliver(publishers, timeout: float = STOP_DELIVERY_TIMEOUT, cancelled=lambda: False) -> list[str]:
    """At a clean stop: wait (at most ``timeout`` [s] in all, or until ``cancelled()``) until every matched
    reader has acknowledged everything ``publishers`` published; the topics not acknowledged in time.

    Without it a reader matched late (one this writer matched before the reader matched it back) or a
    lagging one loses the last samples when the writer's process exits.
    """
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout
    waiting = list(publishers)
    while waiting and not cancelled() and time.monotonic() < deadline:
        waiting = [p for p in waiting if not p.wait_for_all_acked(Duration(seconds=AckWindow.POLL))]
    return [p.topic_name for p in waiting]
