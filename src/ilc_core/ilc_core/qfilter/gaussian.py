"""Time-varying Gaussian Q-filter (Bristow eq. 9, 11), stored and applied as a band.

Row k of the causal Q holds the one-sided Gaussian taps of bandwidth Omega(k), eq. (11):

    q_k(l) = exp(-l^2 T^2 Omega(k)^2 / ln 4) / sum_{i=0}^{M} exp(-i^2 T^2 Omega(k)^2 / ln 4),  0 <= l <= M,

and (Q x)(k) = sum_l q_k(l) x(k - l) (eq. 9 with its row-index typos corrected, extraction §2.2).
Rows near the trial start are truncated, not renormalised (extraction recommendation), so
every row sums to at most 1. The non-causal variant is the two-sided kernel over -M..M,
normalised over -M..M and truncated at both trial ends (extraction §2.4).

Storage is the (M+1) x N (or (2M+1) x N) tap array, one contiguous row per lag; products cost O(N M).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse

from ilc_core.law import LawError

LN4 = math.log(4.0)


def default_width(sample_time: float, omega_min: float) -> int:
    """M = ceil(4 sqrt(ln 4) / (T Omega_min)): the lowest-bandwidth kernel is not cut off (extraction §3.4)."""
    if not omega_min > 0:
        raise LawError(f"lowest bandwidth Omega_min must be > 0 rad/s to size the filter, got {omega_min}")
    return max(1, math.ceil(4.0 * math.sqrt(LN4) / (sample_time * omega_min)))


def validate_bandwidth(omega, n_samples: int, sample_time: float) -> np.ndarray:
    """Omega(k) as a float64 array of length N inside [0, pi/T] rad/s, or LawError naming it."""
    omega = np.asarray(omega, dtype=np.float64)
    if omega.ndim == 0:
        omega = np.full(n_samples, float(omega))
    if omega.shape != (n_samples,):
        raise LawError(f"bandwidth profile Omega has shape {omega.shape}, expected ({n_samples},)")
    if not np.all(np.isfinite(omega)):
        raise LawError("bandwidth profile Omega has non-finite samples")
    top = math.pi / sample_time
    bad = np.flatnonzero((omega < 0) | (omega > top * (1 + 1e-12)))
    if bad.size:
        raise LawError(f"bandwidth profile Omega[{bad[0]}] = {omega[bad[0]]:.6g} rad/s outside [0, pi/T = {top:.6g}]")
    return omega


def gaussian_taps(omega, sample_time: float, width: int, causal: bool = True) -> np.ndarray:
    """Tap array of eq. (11): shape (N, M+1) for lags 0..M (causal) or (N, 2M+1) for lags -M..M."""
    omega = np.atleast_1d(np.asarray(omega, dtype=np.float64))
    lags = np.arange(0 if causal else -width, width + 1, dtype=np.float64)
    w = np.exp(-np.square(np.outer(omega * sample_time, lags)) / LN4)
    return w / w.sum(axis=1, keepdims=True)


class TimeVaryingQ:
    """Banded time-varying Gaussian Q of eq. (9)/(11).

    Parameters
    ----------
    omega : array_like or float
        Bandwidth profile Omega(k) [rad/s], k = 0..N-1, each in [0, pi/T].
    sample_time : float
        T [s].
    width : int
        M, the number of taps on each used side.
    causal : bool
        One-sided (lower-triangular, Theorems 1-3 apply) or two-sided (non-causal) kernel.
    n_samples : int, optional
        N when ``omega`` is a scalar.
    """

    def __init__(self, omega, sample_time: float, width: int, causal: bool = True, n_samples: int | None = None):
        if not (isinstance(width, int | np.integer) and width >= 1):
            raise LawError(f"Q-filter width M must be an integer >= 1, got {width!r}")
        n = np.size(omega) if n_samples is None else int(n_samples)
        self.omega = validate_bandwidth(omega, n, sample_time)
        self.sample_time = float(sample_time)
        self.width = int(width)
        self.causal = bool(causal)
        self._lag_taps = np.ascontiguousarray(gaussian_taps(self.omega, sample_time, self.width, causal).T)
        self._lags = range(0 if causal else -self.width, self.width + 1)

    @property
    def taps(self) -> np.ndarray:
        """Tap array (N, number of lags): row k holds q_k(l) for the lags in order (a view)."""
        return self._lag_taps.T

    @property
    def n_samples(self) -> int:
        return self.omega.size

    def diagonal(self) -> np.ndarray:
        """q_k(0) for every row (the diagonal of Q, used by eq. 10)."""
        return self._lag_taps[0 if self.causal else self.width].copy()

    def apply(self, x) -> np.ndarray:
        """(Q x)(k) = sum_l q_k(l) x(k - l), samples outside the trial taken as zero; O(N M)."""
        x = np.asarray(x, dtype=np.float64)
        n, y = x.size, np.zeros(x.size)
        for w, l in zip(self._lag_taps, self._lags):  # one contiguous tap vector per lag
            if l >= 0:
                y[l:] += w[l:] * x[: n - l]
            else:
                y[: n + l] += w[: n + l] * x[-l:]
        return y

    def apply_transpose(self, x) -> np.ndarray:
        """Q^T x; O(N M)."""
        x = np.asarray(x, dtype=np.float64)
        n, y = x.size, np.zeros(x.size)
        for w, l in zip(self._lag_taps, self._lags):
            if l >= 0:
                y[: n - l] += w[l:] * x[l:]
            else:
                y[-l:] += w[: n + l] * x[: n + l]
        return y

    def to_sparse(self) -> sparse.csr_matrix:
        """Q as a sparse banded matrix (certificates on moderate N)."""
        n = self.n_samples
        rows, cols, vals = [], [], []
        for w, l in zip(self._lag_taps, self._lags):
            k = np.arange(max(l, 0), min(n, n + l))
            rows.append(k)
            cols.append(k - l)
            vals.append(w[k])
        return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))

    def matrix(self) -> np.ndarray:
        """Dense Q (tests and small-N certificates only)."""
        return self.to_sparse().toarray()
