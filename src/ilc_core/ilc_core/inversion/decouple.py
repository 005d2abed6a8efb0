"""Decoupling of a linear map into stable and unstable modes (Spiegel eq. 4.9 / 5.53).

The dissertation uses the real block-Jordan form; we use an ordered real Schur form
A = Z T Z^T (stable eigenvalues first) and remove the coupling block with one Sylvester
equation, which is numerically robust under repeated eigenvalues (extraction A18):

    W = [[I, X], [0, I]],  T11 X - X T22 = -T12   =>   W^-1 T W = diag(T11, T22).

Convention (Ch. 4, eq. 4.9): A_tilde = V^-1 A V = diag(A_s, A_u), eta = V eta_tilde.
For Ch. 5's x_tilde = V5 x use V5 = V^-1 (extraction A17).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ilc_core.law import LawError


class InversionError(LawError):
    """A model's inverse does not meet the assumptions of stable inversion."""


@dataclass(frozen=True)
class Dichotomy:
    """V, V^-1 and the number n_s of stable modes; A_tilde = V^-1 A V is block diagonal."""

    V: np.ndarray
    V_inv: np.ndarray
    n_stable: int
    A_tilde: np.ndarray

    @property
    def A_s(self) -> np.ndarray:
        return self.A_tilde[: self.n_stable, : self.n_stable]

    @property
    def A_u(self) -> np.ndarray:
        return self.A_tilde[self.n_stable :, self.n_stable :]


def dichotomy(A, margin: float = 1e-8) -> Dichotomy:
    """Stable/unstable decoupling of the square matrix A.

    Parameters
    ----------
    A : array_like, shape (n, n)
    margin : float
        Eigenvalues with | |lambda| - 1 | <= margin are rejected (no exponential dichotomy).

    Raises
    ------
    InversionError
        If A is not finite or has an eigenvalue on (within ``margin`` of) the unit circle.
    """
    A = np.atleast_2d(np.asarray(A, dtype=np.float64))
    n = A.shape[0]
    if A.shape != (n, n) or not np.all(np.isfinite(A)):
        raise InversionError(f"decoupling needs a finite square matrix, got shape {A.shape}")
    if n == 0:
        return Dichotomy(np.zeros((0, 0)), np.zeros((0, 0)), 0, np.zeros((0, 0)))
    eig = np.abs(np.linalg.eigvals(A))
    near = np.abs(eig - 1.0) <= margin
    if np.any(near):
        raise InversionError(f"inverse dynamics have {int(near.sum())} eigenvalue(s) on the unit circle "
                             f"(|lambda| = {eig[near][0]:.12g}): no stable inverse (A5.9 / 4.9)")
    T, Z, n_s = sla.schur(A, output="real", sort=lambda re, im: re * re + im * im < 1.0)
    X = sla.solve_sylvester(T[:n_s, :n_s], -T[n_s:, n_s:], -T[:n_s, n_s:])
    W = np.eye(n)
    W[:n_s, n_s:] = X
    W_inv = np.eye(n)
    W_inv[:n_s, n_s:] = -X
    V, V_inv = Z @ W, W_inv @ Z.T
    A_tilde = V_inv @ A @ V
    A_tilde[:n_s, n_s:] = 0.0  # exactly zero by construction (round-off only)
    A_tilde[n_s:, :n_s] = 0.0
    return Dichotomy(V, V_inv, int(n_s), A_tilde)
