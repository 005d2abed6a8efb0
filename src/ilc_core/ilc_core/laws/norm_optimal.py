"""Norm-optimal ILC on a lifted LTI model, solved by a Riccati recursion (no N x N matrices).

Per trial (beyond Bristow; compare IterativeLearningControl2.jl's OptimizationILC):

    u_{j+1} = argmin  ||e_{j+1}||^2_Qe + ||u_{j+1}||^2_R + ||u_{j+1} - u_j||^2_S,
    e_{j+1} = e_hat_j - P (u_{j+1} - u_j)     (model prediction, aligned error of eq. 3),

with Qe = q_e diag(1 on the trial, 0 on the m-sample tail), R = r I, S = s I. The normal
equations (P^T Qe P + (r + s) I) u = P^T Qe z + s u_j, z = e_hat_j + P u_j, are the finite-horizon
LQ tracking problem of the aligned realisation x(k+1) = A x + B u, y_hat = C x + D u, x(0) = 0.
Its Riccati gains are computed once at construction (O(N n^3), memory O(N n^2)); each update is
one backward (co-state) and one forward sweep, O(N n^2).
"""

from __future__ import annotations

import numpy as np

from ilc_core.law import Law, LawError
from ilc_core.lifted import LiftedLTI
from ilc_core.qfilter import TimeVaryingQ


def check_problem(law: str, n_samples: int, model: LiftedLTI, weights) -> np.ndarray:
    """The weights (q_e, r, s) as an array, after the checks every norm-optimal law makes (LawError)."""
    if model.n_samples != n_samples:
        raise LawError(f"model has N={model.n_samples}, reference has N={n_samples}")
    if model.state_space is None:
        raise LawError(f"{law} ILC needs a model with a state-space realisation")
    weights = np.array(weights, dtype=np.float64)
    if not np.all(np.isfinite(weights)) or np.any(weights < 0) or weights[1] + weights[2] <= 0:
        raise LawError(f"{law} weights (q_e, r, s) = {tuple(weights)} must be >= 0 with r + s > 0")
    return weights


class NormOptimalLaw(Law):
    """Norm-optimal ILC (lifted, Riccati-solved).

    Parameters
    ----------
    reference : array_like
        r, length N.
    model : LiftedLTI
        Control model with a state-space realisation (``LiftedLTI.from_transfer_function``).
    weight_error, weight_input, weight_change : float
        q_e, r, s >= 0 with r + s > 0 [1 / unit^2 of error, input, input change].
    qfilter : TimeVaryingQ, optional
        Robustness filter applied to the optimum, u_{j+1} = Q u*_{j+1} (as Q in Bristow eq. 5); None = I.
    """

    name = "norm-optimal"

    def __init__(self, reference, model: LiftedLTI, weight_error: float = 1.0, weight_input: float = 0.0,
                 weight_change: float = 1e-2, qfilter: TimeVaryingQ | None = None):
        super().__init__(reference)
        weights = check_problem(self.name, self.n_samples, model, (weight_error, weight_input, weight_change))
        if qfilter is not None and qfilter.n_samples != self.n_samples:
            raise LawError(f"Q-filter has N={qfilter.n_samples}, reference has N={self.n_samples}")
        self.q = qfilter
        self.model = model
        self.weight_error, self.weight_input, self.weight_change = map(float, weights)
        self._riccati()

    def _riccati(self) -> None:
        ss, n = self.model.state_space, self.n_samples
        a, b, c, d = ss.A, ss.B[:, 0], ss.C[0], ss.D
        qe = self.weight_error * self.model.output_weights()
        w = self.weight_input + self.weight_change
        nx = a.shape[0]
        p = np.zeros((nx, nx))
        self._h = np.empty(n)
        self._k = np.empty((n, nx))
        for k in range(n - 1, -1, -1):
            pb = p @ b
            self._h[k] = qe[k] * d * d + w + b @ pb
            sxv = qe[k] * c * d + a.T @ pb
            self._k[k] = sxv / self._h[k]
            p = qe[k] * np.outer(c, c) + a.T @ p @ a - np.outer(sxv, sxv) / self._h[k]
            p = 0.5 * (p + p.T)
        self._closed = a[None, :, :] - b[None, :, None] * self._k[:, None, :]  # A - B K_k
        self._qe, self._w = qe, w
        self._abcd = (a, b, c, d)

    def solve(self, z: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """argmin ||z - P u||^2_Qe + r ||u||^2 + s ||u - u_prev||^2 by backward/forward sweeps."""
        a, b, c, d = self._abcd
        n, nx = self.n_samples, a.shape[0]
        w_ubar = self.weight_change * u_prev  # w * ubar, ubar = s u_prev / (r + s)
        qz = self._qe * z
        # co-state: p_k = (A - B K_k)^T p_{k+1} + qe z_k (C - K_k D) - w ubar_k K_k
        inhom = qz[:, None] * (c[None, :] - self._k * d) - w_ubar[:, None] * self._k
        costate = np.zeros((n + 1, nx))
        for k in range(n - 1, -1, -1):
            costate[k] = self._closed[k].T @ costate[k + 1] + inhom[k]
        sv = qz * d + w_ubar + costate[1:] @ b  # the input-linear term of stage k
        feed = sv / self._h
        x, u = np.zeros(nx), np.empty(n)
        for k in range(n):
            u[k] = feed[k] - self._k[k] @ x
            x = a @ x + b * u[k]
        return u

    def _update(self, u, y):
        z = self.model.align(self.error(y)) + self.model.apply(u)  # target of P u_{j+1}
        u_opt = self.solve(z, u)
        return u_opt if self.q is None else self.q.apply(u_opt)
