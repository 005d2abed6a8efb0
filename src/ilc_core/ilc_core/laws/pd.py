"""PD-type ILC with an optional (time-varying) Q-filter: u_{j+1} = Q (u_j + L_e e_j) (Bristow eq. 5, 8).

L_e is lower-triangular Toeplitz with l_e(0) = kp + kd, l_e(1) = -kd (extraction §2.3), acting on the
aligned error e_hat(k) = e(k + m) of the lifted model, i.e.

    u_{j+1}(k) = Q[ u_j(k) + kp e_j(k+m) + kd (e_j(k+m) - e_j(k+m-1)) ].

kd is the gain on the per-sample difference (multiply a per-second derivative gain by 1/T).
Assumption 1, |1 - l_e(0) p(0)| < 1, is checked at construction.
"""

from __future__ import annotations

import numpy as np

from ilc_core.law import Law, LawError
from ilc_core.lifted import LiftedLTI, toeplitz_matvec
from ilc_core.qfilter import TimeVaryingQ


def pd_learning_column(kp: float, kd: float) -> np.ndarray:
    """First column of L_e (eq. 8): [kp + kd, -kd]."""
    return np.array([kp + kd, -kd], dtype=np.float64)


def check_assumption_1(le0: float, p0: float) -> float:
    """|1 - l_e(0) p(0)| (Assumption 1); raise LawError naming the learning gain if it is >= 1."""
    margin = abs(1.0 - le0 * p0)
    if not np.isfinite(margin) or margin >= 1.0:
        raise LawError(f"learning gain l_e(0) = kp + kd = {le0:.6g} violates Assumption 1: "
                       f"|1 - l_e(0) p(0)| = {margin:.6g} >= 1 with p(0) = {p0:.6g} (need 0 < l_e(0) p(0) < 2)")
    return margin


class PDTypeLaw(Law):
    """PD-type ILC (eq. 5, 8) on a lifted LTI model, with a fixed Q (``None`` = identity).

    Parameters
    ----------
    reference : array_like
        r, length N [output units].
    model : LiftedLTI
        Control model (supplies the alignment and p(0)).
    kp, kd : float
        Proportional gain and per-sample difference gain [input units / output units].
    qfilter : TimeVaryingQ, optional
        Fixed Q-filter of length N.
    """

    name = "pd"

    def __init__(self, reference, model: LiftedLTI, kp: float, kd: float, qfilter: TimeVaryingQ | None = None):
        super().__init__(reference)
        if model.n_samples != self.n_samples:
            raise LawError(f"model has N={model.n_samples}, reference has N={self.n_samples}")
        if not (np.isfinite(kp) and np.isfinite(kd)):
            raise LawError(f"PD gains must be finite, got kp={kp}, kd={kd}")
        if qfilter is not None and qfilter.n_samples != self.n_samples:
            raise LawError(f"Q-filter has N={qfilter.n_samples}, reference has N={self.n_samples}")
        self.model = model
        self.kp, self.kd = float(kp), float(kd)
        self.learning_column = pd_learning_column(self.kp, self.kd)
        # Assumption 1 is about the lower-triangular lifted map: with a non-causal (zero-phase) Q it is not
        # triangular and the convergence condition is the Q design's, not this one.
        causal = qfilter is None or qfilter.causal
        self.assumption_1_margin = check_assumption_1(self.learning_column[0], model.markov[0]) if causal else None
        self.q = qfilter

    def learning_step(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """u_j + L_e e_hat_j (the argument of Q in eq. 5)."""
        return u + toeplitz_matvec(self.learning_column, self.model.align(self.error(y)))

    def _update(self, u, y):
        v = self.learning_step(u, y)
        return v if self.q is None else self.q.apply(v)
