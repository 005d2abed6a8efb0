"""Lifted learning update, plain (Spiegel eq. 3.7) or filtered (eq. 5.81).

    plain:     u_l+ = u_l + L (r_l - y_l)                       (3.7)
    filtered:  u_l+ = E Q (u_l + L (r_l - Q y_l))               (5.81)

u_l, y_l, r_l are lifted vectors (:class:`ilc_core.nonlinear.Lifting` does the shift);
Q = I F I F is the zero-phase low-pass (eq. 5.80) with F the lower-triangular Toeplitz
matrix of a causal filter's impulse response, applied as forward filter / reverse /
filter / reverse with zero initial conditions (no filtfilt edge matching, extraction A32);
E zeroes the first and last ``edge`` samples. The learning direction L e is supplied by
each law (ILILC, gradient, Newton, P-type).
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
import scipy.signal as ss

from ilc_core.law import Law, LawError
from ilc_core.nonlinear.lifting import Lifting


class ZeroPhaseFilter:
    """Q = I F I F of eq. 5.80 for a causal IIR filter F(z) = num(z) / den(z).

    Parameters
    ----------
    num, den : array_like
        Coefficients in descending powers of z, den[0] != 0; e.g. Spiegel's C^LP (5.64),
        b z (z + 1) / (z^2 + a1 z + a2) -> num = [b, b, 0], den = [1, a1, a2].
    """

    def __init__(self, num, den):
        self.num = np.atleast_1d(np.asarray(num, dtype=np.float64))
        self.den = np.atleast_1d(np.asarray(den, dtype=np.float64))
        finite = np.all(np.isfinite(self.num)) and np.all(np.isfinite(self.den))
        if self.den.size == 0 or self.den[0] == 0 or not finite:
            raise LawError("zero-phase filter needs finite coefficients and den[0] != 0")
        if self.num.size > self.den.size:
            raise LawError("zero-phase filter F must be proper (causal)")
        # descending powers of z -> delay form for lfilter (pad numerator to the denominator order)
        self._b = np.concatenate([np.zeros(self.den.size - self.num.size), self.num])
        if self.den.size > 1 and np.any(np.abs(np.roots(self.den)) >= 1.0):
            raise LawError("zero-phase filter F must be stable")

    def forward(self, x) -> np.ndarray:
        """F x: causal filtering with zero initial conditions (lower-triangular Toeplitz)."""
        return ss.lfilter(self._b, self.den, x)

    def __call__(self, x) -> np.ndarray:
        """Q x = I F I F x (eq. 5.80), O(n)."""
        return self.forward(self.forward(np.asarray(x, dtype=np.float64))[::-1])[::-1]

    def matrix(self, n: int) -> np.ndarray:
        """Dense n x n Q (tests)."""
        return np.column_stack([self(e) for e in np.eye(n)])


class LiftedLaw(Law):
    """Base of laws of the form (3.7) / (5.81) on lifted vectors.

    Parameters
    ----------
    reference : array_like
        Full-length reference r(0..n-1).
    lifting : Lifting
        The model's (or inverse's) shift; its n_samples must equal the reference's length.
    q_filter : ZeroPhaseFilter, optional
        Q of eq. 5.80/5.81; None for the plain law (3.7).
    edge : int
        Samples zeroed at each end by E (Ch. 5: 35); 0 for none.
    """

    def __init__(self, reference, lifting: Lifting, q_filter: ZeroPhaseFilter | None = None, edge: int = 0):
        super().__init__(reference)
        if lifting.n_samples != self.n_samples:
            raise LawError(f"model trial length {lifting.n_samples} differs from the reference's {self.n_samples}")
        edge = int(edge)
        if not 0 <= 2 * edge < lifting.size:
            raise LawError(f"edge mask of {edge} samples at each end leaves nothing of {lifting.size} samples")
        self.lifting, self.q_filter, self.edge = lifting, q_filter, edge
        self.r_lifted = lifting.output(self.reference)

    @abstractmethod
    def direction(self, u_l: np.ndarray, y_l: np.ndarray, e_l: np.ndarray) -> np.ndarray:
        """The learning step L_l e_l for lifted input u_l, measured output y_l, error e_l."""

    def _update(self, u, y):
        lift = self.lifting
        u_l, y_l = lift.input(u), lift.output(y)
        q = self.q_filter
        e_l = self.r_lifted - (q(y_l) if q is not None else y_l)
        u_next = u_l + self.direction(u_l, y_l, e_l)
        if q is not None:
            u_next = q(u_next)
        if self.edge:
            u_next[: self.edge] = 0.0
            u_next[-self.edge :] = 0.0
        return lift.full_input(u_next, tail=u)


class LiftedPTypeLaw(LiftedLaw):
    """Lifted P-type ILC, L = P I (eq. 5.84-5.85), usable inside the filtered form (5.81).

    ``gain`` P is in input units per output unit (Ch. 5: V/m).
    """

    name = "ptype"

    def __init__(self, reference, lifting: Lifting, gain: float, q_filter=None, edge: int = 0):
        super().__init__(reference, lifting, q_filter, edge)
        if not np.isfinite(gain):
            raise LawError(f"P-type gain must be finite, got {gain}")
        self.gain = float(gain)

    def direction(self, u_l, y_l, e_l):
        return self.gain * e_l
