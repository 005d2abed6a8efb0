"""Topic names and QoS profiles of the trial-to-trial contract (one place; docs/your_machine.md).

Topics are relative, so one namespace per plant channel composes (/printhead, /murd/x, ...).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

TRIAL_TOPIC = "trial"
FEEDFORWARD_TOPIC = "feedforward"
STATUS_TOPIC = "learning_status"

# Trial: reliable, keep-last 10; transient-local so that a restarted learner gets the trials it missed.
TRIAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Feedforward: reliable, transient-local, depth 1 (a restarted plant gets the latest).
FEEDFORWARD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
# What a plant subscribes with: deeper, so that a burst of feedforward is not collapsed.
FEEDFORWARD_SUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
# LearningStatus: reliable, transient-local, keep-last 100, so that a monitor or logger that joins
# late (or discovers the topic after the first trials) still gets the recent history.
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
