"""ROS-free checks and conversions shared by plant nodes, device drivers and the learner.

Every check returns ``None`` for good data or a specific, human-readable reason. Checks that
only need a message's sizes and scalars (``trial_header_problem``) run before any array is
copied out of the message, so an oversized message costs no more than its length check.
"""

from __future__ import annotations

import array
import math

import numpy as np

MAX_NAME_CHARS = 256        # longest plant / law name a message may carry
LOG_NAME_CHARS = 64         # a name is cut to this many characters in a logged reason
PLAUSIBLE_OUTPUT_FACTOR = 1e6  # |y| above this many times max|r| is not a measurement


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


def short(text: str, limit: int = LOG_NAME_CHARS) -> str:
    """``repr(text)``, cut to ``limit`` characters with the full length stated (for log lines)."""
    if len(text) <= limit:
        return repr(text)
    return repr(text[:limit]) + f"... ({len(text)} characters)"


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
        return f"feedforward is for plant {short(msg_plant)}, this is {plant!r}"
    if sample_time > 0 and not math.isclose(sample_time, expected_sample_time, rel_tol=1e-9, abs_tol=0.0):
        return f"feedforward sample time {sample_time:g} s differs from the plant's {expected_sample_time:g} s"
    return vector_problem("feedforward input", u, n)


def sample_time_problem(sample_time: float, expected: float) -> str | None:
    """Why a message's ``sample_time`` [s] is not the receiver's ``expected`` one (finite, > 0, rtol 1e-9)."""
    if not (math.isfinite(sample_time) and sample_time > 0):
        return f"sample time {sample_time!r} s is not a finite positive number"
    if not math.isclose(sample_time, expected, rel_tol=1e-9, abs_tol=0.0):
        return f"sample time {sample_time:.9g} s differs from the learner's {expected:.9g} s"
    return None


def trial_header_problem(plant: str, n: int, sample_time: float, msg_plant: str, msg_sample_time: float,
                         lengths: dict[str, int]) -> str | None:
    """Why a Trial cannot be used, judged from its plant name, sample time [s] and array ``lengths``
    alone (call it before copying the arrays: a 240 MB message is refused by its length)."""
    if len(msg_plant) > MAX_NAME_CHARS:
        return f"plant name has {len(msg_plant)} characters (at most {MAX_NAME_CHARS}): {short(msg_plant)}"
    if msg_plant != plant:
        return f"trial is from plant {short(msg_plant)}, this learner is for {plant!r}"
    problem = sample_time_problem(msg_sample_time, sample_time)
    if problem:
        return problem
    for name, size in lengths.items():
        if size != n:
            return f"{name} has {size} samples, expected {n}"
    return None


def trial_bytes_bound(n: int) -> int:
    """Most bytes a serialised (CDR) Trial of N = ``n`` samples may take: three float64[n] arrays, names of
    at most MAX_NAME_CHARS characters and 1 KiB for the scalars, the header and alignment."""
    return 3 * (8 * n + 8) + 2 * (MAX_NAME_CHARS + 8) + 1024


def output_magnitude_problem(reference: np.ndarray, y: np.ndarray,
                             factor: float = PLAUSIBLE_OUTPUT_FACTOR) -> str | None:
    """Why the output ``y`` is not a plausible measurement of a trial tracking ``reference``:
    a sample above ``factor`` x max|r| (skipped for a zero reference)."""
    scale = float(np.max(np.abs(reference))) if reference.size else 0.0
    peak = float(np.max(np.abs(y))) if y.size else 0.0
    if scale > 0 and peak > factor * scale:
        k = int(np.argmax(np.abs(y)))
        return (f"output sample {y[k]:.3g} at k={k} exceeds {factor:g} x max|r| = {factor * scale:.3g}: "
                "not a plausible measurement")
    return None


def trial_problem(plant: str, reference: np.ndarray, sample_time: float, msg_plant: str, msg_sample_time: float,
                  r: np.ndarray, u: np.ndarray, y: np.ndarray) -> str | None:
    """Why a Trial cannot be learnt from by a learner for ``plant`` with ``reference`` sampled at
    ``sample_time`` [s]: header (name, sample time, lengths), finite samples, the reference, the output's
    magnitude."""
    n = reference.size
    problem = trial_header_problem(plant, n, sample_time, msg_plant, msg_sample_time,
                                   {"reference": r.size, "input": u.size, "output": y.size})
    if problem:
        return problem
    for name, v in (("reference", r), ("input", u), ("output", y)):
        problem = vector_problem(name, v, n)
        if problem:
            return problem
    if not np.allclose(r, reference, rtol=1e-12, atol=1e-15):
        k = int(np.argmax(np.abs(r - reference)))
        return f"trial reference differs from the learner's (first large difference at k={k})"
    return output_magnitude_problem(reference, y)
