"""Products with a lower-triangular Toeplitz matrix T[a, b] = c(a - b), a >= b (Bristow eq. 3, 8).

Only the first column c is stored. Short columns use direct convolution, long ones FFT
convolution (scipy.signal.oaconvolve), so a product costs O(N log N) memory O(N).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import oaconvolve

_DIRECT_LIMIT = 64  # columns with at most this many nonzeros use np.convolve


def _trim(c: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(c)
    return c[: nz[-1] + 1] if nz.size else c[:1]


def toeplitz_matvec(column, x) -> np.ndarray:
    """T x for the lower-triangular Toeplitz T with first column ``column`` (length >= len(x) not needed).

    Parameters
    ----------
    column : array_like
        c(0), c(1), ...; entries beyond len(x) are ignored, missing ones are zero.
    x : array_like
        Vector of length N.
    """
    x = np.asarray(x, dtype=np.float64)
    c = _trim(np.asarray(column, dtype=np.float64)[: x.size])
    if c.size <= _DIRECT_LIMIT or x.size <= _DIRECT_LIMIT:
        return np.convolve(c, x)[: x.size]
    return oaconvolve(c, x)[: x.size]


def toeplitz_rmatvec(column, x) -> np.ndarray:
    """T^T x for the lower-triangular Toeplitz T with first column ``column``."""
    x = np.asarray(x, dtype=np.float64)
    return toeplitz_matvec(column, x[::-1])[::-1]


def dense_toeplitz(column, n: int) -> np.ndarray:
    """The dense n x n lower-triangular Toeplitz matrix (tests and small-N certificates only)."""
    c = np.zeros(n)
    col = np.asarray(column, dtype=np.float64)[:n]
    c[: col.size] = col
    idx = np.arange(n)
    diff = idx[:, None] - idx[None, :]
    return np.where(diff >= 0, c[np.clip(diff, 0, n - 1)], 0.0)
