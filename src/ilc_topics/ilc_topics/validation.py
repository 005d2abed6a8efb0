"""ROS-free checks and conversions shared by plant nodes, device drivers and the learner.

Every check returns ``None`` for good data or a specific, human-readable reason.
"""

from __future__ import annotations

import array

import numpy as np


def to_array(values) -> array.array:
    """float64 samples -> array('d') (the fast path for float64[] message fields)."""
    a = array.array("d")
    a.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return a


def from_field(values) -> np.ndarray:
    """A float64[] message field (array('d') or sequence) -> a float64 numpy copy."""
    if isinstance(values, array.array) and values.typecode == "d":
        return np.frombuffer(values, dtype=np.float64).copy()
    return np.asarray(values, dtype=np.float64).copy()


def vector_problem(name: str, values: np.ndarray, n: int) -> str | None:
    if values.ndim != 1 or values.size != n:
        return f"{name} has {values.size} samples, expected {n}"
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        return f"{name} has {bad.size} non-finite sample(s), first at k={bad[0]}"
    return None


def feedforward_problem(plant: str, n: int, msg_plant: str, u: np.ndarray, sample_time: float,
                        expected_sample_time: float) -> str | None:
    """Why a Feedforward cannot be applied by plant ``plant`` with N = ``n`` (None if it can)."""
    if msg_plant != plant:
        return f"feedforward is for plant {msg_plant!r}, this is {plant!r}"
    if sample_time > 0 and not np.isclose(sample_time, expected_sample_time, rtol=1e-9, atol=0):
        return f"feedforward sample time {sample_time:g} s differs from the plant's {expected_sample_time:g} s"
    return vector_problem("feedforward input", u, n)


def trial_problem(plant: str, reference: np.ndarray, msg_plant: str, r: np.ndarray, u: np.ndarray,
                  y: np.ndarray) -> str | None:
    """Why a Trial cannot be learnt from by a learner for ``plant`` with ``reference``."""
    if msg_plant != plant:
        return f"trial is from plant {msg_plant!r}, this learner is for {plant!r}"
    n = reference.size
    for name, v in (("reference", r), ("input", u), ("output", y)):
        problem = vector_problem(name, v, n)
        if problem:
            return problem
    if not np.allclose(r, reference, rtol=1e-12, atol=1e-15):
        k = int(np.argmax(np.abs(r - reference)))
        return f"trial reference differs from the learner's (first large difference at k={k})"
    return None
