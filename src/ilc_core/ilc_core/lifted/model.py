"""LiftedLTI: the lifted lower-triangular Toeplitz model of a SISO LTI plant (Bristow eq. 1-3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter, tf2ss

from ilc_core.lifted.toeplitz import dense_toeplitz, toeplitz_matvec, toeplitz_rmatvec


@dataclass(frozen=True)
class StateSpace:
    """Aligned discrete realisation x(k+1) = A x + B u, y_hat(k) = C x + D u, with D = p(0)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float


def relative_degree_of(h, rtol: float = 1e-9) -> int:
    """Index of the first impulse-response sample with |h| > rtol * max|h|."""
    h = np.asarray(h, dtype=np.float64)
    peak = np.max(np.abs(h)) if h.size else 0.0
    if not np.isfinite(peak):
        raise ValueError("impulse response overflows over the trial: the plant grows too fast for this trial length")
    if not peak > 0:
        raise ValueError("impulse response is identically zero: the plant has no relative degree")
    return int(np.flatnonzero(np.abs(h) > rtol * peak)[0])


class LiftedLTI:
    """Lifted N x N model P[a, b] = p(a - b) with p(i) = h(i + m) (eq. 3, one-sample alignment of eq. 1).

    Parameters
    ----------
    impulse_response : array_like
        h(0), h(1), ... of the discrete plant (output units per input unit), at least N + m samples.
    n_samples : int
        Trial length N.
    relative_degree : int, optional
        m; detected from h when omitted.
    sample_time : float
        T [s].
    state_space : StateSpace, optional
        Aligned realisation (needed by Riccati-based laws).
    """

    def __init__(self, impulse_response, n_samples: int, relative_degree: int | None = None,
                 sample_time: float = 1.0, state_space: StateSpace | None = None):
        h = np.asarray(impulse_response, dtype=np.float64)
        if h.ndim != 1 or not np.all(np.isfinite(h)):
            raise ValueError("impulse response must be a finite 1-D array")
        m = relative_degree_of(h) if relative_degree is None else int(relative_degree)
        if not 0 <= m < n_samples:
            raise ValueError(f"relative degree {m} out of range for N={n_samples}")
        if h.size < n_samples + m:
            h = np.concatenate([h, np.zeros(n_samples + m - h.size)])
        self.n_samples = int(n_samples)
        self.relative_degree = m
        self.sample_time = float(sample_time)
        self.impulse_response = h[: n_samples + m].copy()
        self.markov = self.impulse_response[m:].copy()  # aligned p(0..N-1), eq. (2)
        self.state_space = state_space

    @classmethod
    def from_transfer_function(cls, num, den, n_samples: int, sample_time: float = 1.0,
                               relative_degree: int | None = None) -> LiftedLTI:
        """Lifted model of P(z) = num(z)/den(z) (coefficients in descending powers of z)."""
        num = np.atleast_1d(np.asarray(num, dtype=np.float64))
        den = np.atleast_1d(np.asarray(den, dtype=np.float64))
        if den.size < num.size:
            raise ValueError("transfer function must be proper (len(den) >= len(num))")
        num = np.concatenate([np.zeros(den.size - num.size), num])  # same length: z^-1 form
        lead = np.abs(num) <= 1e-12 * np.max(np.abs(num))
        num[: np.argmin(lead)] = 0.0  # round-off leading coefficients (e.g. from ZOH) are exact zeros
        impulse = np.zeros(n_samples + den.size)
        impulse[0] = 1.0
        h = lfilter(num, den, impulse)  # h(i), "dividing the denominator into the numerator"
        m = relative_degree_of(h) if relative_degree is None else int(relative_degree)
        return cls(h, n_samples, m, sample_time, _aligned_realisation(num, den, m))

    # --- the alignment (one place) -----------------------------------------------------------
    def align(self, signal) -> np.ndarray:
        """Trial-indexed signal -> aligned vector v(k) = signal(k + m), tail of m zeros."""
        s = np.asarray(signal, dtype=np.float64)
        out = np.zeros(self.n_samples)
        out[: self.n_samples - self.relative_degree] = s[self.relative_degree:]
        return out

    def unalign(self, aligned) -> np.ndarray:
        """Aligned vector -> trial-indexed signal (first m samples zero): inverse of ``align`` on its range."""
        a = np.asarray(aligned, dtype=np.float64)
        out = np.zeros(self.n_samples)
        out[self.relative_degree:] = a[: self.n_samples - self.relative_degree]
        return out

    def output_weights(self) -> np.ndarray:
        """1 where the aligned output lies inside the trial, 0 on the m-sample tail."""
        w = np.ones(self.n_samples)
        w[self.n_samples - self.relative_degree:] = 0.0
        return w

    # --- products ----------------------------------------------------------------------------
    def apply(self, u) -> np.ndarray:
        """Aligned lifted output P u (eq. 3 without d)."""
        return toeplitz_matvec(self.markov, u)

    def apply_transpose(self, v) -> np.ndarray:
        """P^T v."""
        return toeplitz_rmatvec(self.markov, v)

    def simulate(self, u) -> np.ndarray:
        """Trial-indexed output y(k) = sum_i h(k - i) u(i), zero initial state."""
        return toeplitz_matvec(self.impulse_response[: self.n_samples], u)

    def matrix(self) -> np.ndarray:
        """Dense P (N x N); for tests and small-N certificates only."""
        return dense_toeplitz(self.markov, self.n_samples)

    def frequency_response(self, theta) -> np.ndarray:
        """Aligned P(e^{j theta}) = sum_i p(i) e^{-j theta i} (truncated to N taps)."""
        theta = np.atleast_1d(np.asarray(theta, dtype=np.float64))
        i = np.arange(self.markov.size)
        return np.exp(-1j * np.outer(theta, i)) @ self.markov


def _aligned_realisation(num: np.ndarray, den: np.ndarray, m: int) -> StateSpace:
    """Realisation of p(i) = h(i + m): C' = C A^m, D' = C A^(m-1) B for m >= 1."""
    A, B, C, D = tf2ss(np.trim_zeros(num, "f"), den)
    if m == 0:
        return StateSpace(A, B, C, float(D[0, 0]))
    Am1 = np.linalg.matrix_power(A, m - 1)
    return StateSpace(A, B, C @ Am1 @ A, float((C @ Am1 @ B)[0, 0]))
