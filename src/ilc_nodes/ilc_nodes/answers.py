"""Which recorded trials still lack the learner's answer: what the trial logger waits for at a stop.

A learner answers an accepted Trial k on ``NS/trial`` with Feedforward k + 1 on ``NS/feedforward`` and
LearningStatus k on ``NS/learning_status``. A reliable reader that lost samples in the transport (a
logger stalled long enough for the shared-memory or socket buffers to overflow; a lost UDP packet)
gets them again only after the writer's next heartbeat, and holds every later sample of that writer
until then (in-order delivery). Fast DDS's heartbeat period is 3 s; a writer of large samples also
sends one with its data, a writer of small ones (LearningStatus, ~150 B) does not: measured after a
1.5 s stall of the logger, statuses arrived up to 3.08 s after their trials (tests/test_logger_completeness.py).
A stop inside that time would cut them off, so the logger waits for the answers it is owed.

ROS-free: the trial index is read from the CDR bytes (the three ilc_msgs types begin alike).
"""

from __future__ import annotations

import struct

TRIAL, FEEDFORWARD, STATUS = "ilc_msgs/msg/Trial", "ilc_msgs/msg/Feedforward", "ilc_msgs/msg/LearningStatus"
ANSWER_OFFSET = {FEEDFORWARD: 1, STATUS: 0}  # answer index - trial index
# Trial indices remembered per topic: the newest WINDOW (an answer older than that has long come or never
# will); a set is cut back to them when it reaches 2 WINDOW, so memory stays bounded on a run of any length.
WINDOW = 10_000


def trial_index(data: bytes) -> int:
    """The ``trial`` field of a serialised Trial, Feedforward or LearningStatus (CDR, either byte order).

    Each begins ``std_msgs/Header header`` (int32 sec, uint32 nanosec, string frame_id), ``string plant``,
    ``int64 trial``; offsets are aligned within the body, after the 4-byte encapsulation header."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError("not a CDR message (bad encapsulation header)")
    order = "<" if data[1] == 1 else ">"
    body = memoryview(data)[4:]
    pos = 8  # past the stamp
    for _ in range(2):  # frame_id, plant: uint32 length (with the NUL), then the bytes
        pos += -pos % 4
        (length,) = struct.unpack_from(order + "I", body, pos)
        pos += 4 + length
    pos += -pos % 8
    (trial,) = struct.unpack_from(order + "q", body, pos)
    return trial


def namespace_of(topic: str) -> str:
    return topic.rsplit("/", 1)[0]


class Answers:
    """Trial indices recorded per namespace (the newest WINDOW per topic), and the answers to them not recorded
    yet."""

    def __init__(self):
        self.seen: dict[tuple[str, str], set[int]] = {}  # (namespace, msgtype) -> trial indices

    def record(self, topic: str, msgtype: str, data: bytes) -> None:
        try:
            index = trial_index(data)
        except (ValueError, struct.error):  # malformed: nothing to wait for
            return
        indices = self.seen.setdefault((namespace_of(topic), msgtype), set())
        indices.add(index)
        if len(indices) >= 2 * WINDOW:
            newest = max(indices)
            indices.difference_update([k for k in indices if k <= newest - WINDOW])

    def owed(self, answering: set[tuple[str, str]]) -> dict[tuple[str, str], list[int]]:
        """(namespace, msgtype) -> the indices of the answers not recorded, for each (namespace,
        answer msgtype) in ``answering`` (recorded, with a publisher matched)."""
        out = {}
        for (ns, msgtype), indices in self.seen.items():
            if msgtype != TRIAL:
                continue
            oldest = max(indices) - WINDOW
            recent = {k for k in indices if k > oldest}
            for answer, offset in ANSWER_OFFSET.items():
                if (ns, answer) in answering:
                    missing = sorted({k + offset for k in recent} - self.seen.get((ns, answer), set()))
                    if missing:
                        out[(ns, answer)] = missing
        return out
