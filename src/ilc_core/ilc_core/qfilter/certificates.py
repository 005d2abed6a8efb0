"""Stability certificates of Q-filtered ILC (Bristow Theorems 1-3, Lemma 1, Appendix eq. 23-33).

A = Q (I - L_e P) is the iteration matrix of eq. (6).

* ``eigenvalue_margin``: eq. (10) for lower-triangular Q, L_e, P: max_k |q_k(0)(1 - l_e(0) p(0))|;
  the system is stable iff it is < 1 (Theorem 1 via eq. 7).
* ``spectral_radius``: eq. (7) on a dense A (any Q, small N).
* ``lyapunov_certificate``: M from A^T M A - M = -eta I (23); gamma (27), kappa (29);
  gamma and kappa do not depend on eta (M(eta) = eta M(1)).
* ``dwell_time_bound``: n_bar = ln kappa / ln(1/gamma) (Theorem 3, equivalent to kappa gamma^n < 1);
  ``set_dwell_time_bound`` combines a finite family of Q's as in (33).
* ``power_norm``: the direct check ||A^n||_2 on the realised switching sequence (extraction §4.5),
  by Lanczos on the operator (matrix-free, O(N M) per product) or densely for small N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.sparse.linalg import LinearOperator, svds

from ilc_core.lifted import LiftedLTI, toeplitz_matvec, toeplitz_rmatvec
from ilc_core.qfilter.gaussian import TimeVaryingQ


class IterationOperator:
    """A = Q (I - L_e P) as a matrix-free operator (eq. 6), with its transpose; ``q=None`` means Q = I."""

    def __init__(self, q: TimeVaryingQ | None, learning_column, model: LiftedLTI):
        self.q, self.le, self.model = q, np.asarray(learning_column, dtype=np.float64), model

    @property
    def n(self) -> int:
        return self.model.n_samples

    def apply(self, x):
        z = x - toeplitz_matvec(self.le, self.model.apply(x))
        return z if self.q is None else self.q.apply(z)

    def apply_transpose(self, x):
        z = x if self.q is None else self.q.apply_transpose(x)
        return z - self.model.apply_transpose(toeplitz_rmatvec(self.le, z))

    def matrix(self) -> np.ndarray:
        """Dense A (small N only)."""
        eye = np.eye(self.n)
        lep = np.column_stack([toeplitz_matvec(self.le, col) for col in self.model.matrix().T])
        return (eye - lep) if self.q is None else self.q.matrix() @ (eye - lep)


def eigenvalue_margin(q_diagonal, le0: float, p0: float) -> float:
    """max_k |q_k(0) (1 - l_e(0) p(0))| (eq. 10): < 1 means stable (Theorems 1-2)."""
    return float(np.max(np.abs(np.asarray(q_diagonal) * (1.0 - le0 * p0))))


def spectral_radius(a: np.ndarray) -> float:
    """max_i |lambda_i(A)| (eq. 7) for a dense matrix."""
    return float(np.max(np.abs(np.linalg.eigvals(a))))


@dataclass(frozen=True)
class LyapunovCertificate:
    """Lemma 1 for one Q: ||A^j||_2 <= kappa gamma^j (eq. 28-30)."""

    lambda_min: float  # of M at eta = 1
    lambda_max: float
    gamma: float
    kappa: float

    @property
    def dwell_bound(self) -> float:
        return dwell_time_bound(self.gamma, self.kappa)


def lyapunov_certificate(a: np.ndarray, eta: float = 1.0) -> LyapunovCertificate:
    """Solve (23) for M and return gamma (27), kappa (29); eigenvalues reported at eta = 1."""
    if spectral_radius(a) >= 1.0:
        raise ValueError("iteration matrix has spectral radius >= 1: eq. (23) has no positive definite solution")
    m = solve_discrete_lyapunov(a.T, eta * np.eye(a.shape[0]))  # A^T M A - M + eta I = 0
    lam = np.linalg.eigvalsh(0.5 * (m + m.T))
    lam_min, lam_max = float(lam[0]), float(lam[-1])
    gamma = math.sqrt(max(0.0, (lam_max - eta) / lam_max))
    return LyapunovCertificate(lam_min / eta, lam_max / eta, gamma, math.sqrt(lam_max / lam_min))


def dwell_time_bound(gamma: float, kappa: float) -> float:
    """n_bar = ln kappa / ln(1/gamma) (Theorem 3): any dwell n > n_bar gives kappa gamma^n < 1."""
    if gamma <= 0.0:
        return 0.0
    if gamma >= 1.0:
        return math.inf
    return math.log(kappa) / math.log(1.0 / gamma)


def set_dwell_time_bound(certificates) -> tuple[float, float, float]:
    """(gamma_bar, kappa_bar, n_bar) of eq. (33) over a finite family of Lemma-1 certificates (eta = 1).

    lambda_max of M_bar is the largest lambda_max, lambda_min of M_under the smallest lambda_min
    (the Appendix's ">=" must read "<=", extraction §4.3).
    """
    lam_max = max(c.lambda_max for c in certificates)
    lam_min = min(c.lambda_min for c in certificates)
    gamma = math.sqrt(max(0.0, 1.0 - 1.0 / lam_max))
    kappa = math.sqrt(lam_max / lam_min)
    return gamma, kappa, dwell_time_bound(gamma, kappa)


def power_norm(op: IterationOperator, power: int, dense_limit: int = 400, tol: float = 1e-6) -> float:
    """||A^n||_2 (largest singular value of A^n); dense for N <= dense_limit, else Lanczos (svds)."""
    if power < 1:
        raise ValueError(f"power n must be >= 1, got {power}")
    n = op.n
    if n <= dense_limit:
        return float(np.linalg.norm(np.linalg.matrix_power(op.matrix(), power), 2))

    def forward(x):
        x = np.ravel(x)
        for _ in range(power):
            x = op.apply(x)
        return x

    def backward(x):
        x = np.ravel(x)
        for _ in range(power):
            x = op.apply_transpose(x)
        return x

    lin = LinearOperator((n, n), matvec=forward, rmatvec=backward, dtype=np.float64)
    v0 = np.random.default_rng(0).standard_normal(n)
    return float(svds(lin, k=1, tol=tol, v0=v0, return_singular_vectors=False)[0])
