"""LTI stable inversion (Spiegel eq. 4.38-4.42; the LTI case of Cor. 5.2.1 / Thm 5.3).

For x(k+1) = A x + B u, y = C x, x(0) = 0, with relative degree mu (C A^(mu-1) B != 0),
the inverse driven by the lifted output y_l(k) = y(k+mu) is

    x(k+1) = Abar x(k) + Bbar y_l(k),   u(k) = Cbar x(k) + Dbar y_l(k),
    d = C A^(mu-1) B,  Abar = A - B C A^mu / d,  Bbar = B / d,  Cbar = -C A^mu / d,  Dbar = 1 / d.

A biproper model y = C x + D u with D != 0 has relative degree 0 and inverts the same way with
y_l = y, u = (y - C x) / D (beyond the dissertation, which has D = 0):

    d = D,  Abar = A - B C / D,  Bbar = B / D,  Cbar = -C / D,  Dbar = 1 / D,  mu = 0.

Decoupled by :func:`dichotomy`, the stable modes run forward from x_s(0) = 0 and the
unstable modes backward from a zero terminal (eq. 4.40-4.42). The map is linear, so
``jvp`` is the map itself; all products are O(n) recursions.
"""

from __future__ import annotations

import numpy as np

from ilc_core.inversion.decouple import InversionError, dichotomy
from ilc_core.nonlinear.lifted import LiftedMap
from ilc_core.nonlinear.lifting import Lifting, RelativeDegreeError


def lti_inverse_system(A, B, C, D: float = 0.0, tol: float = 1e-12):
    """(Abar, Bbar, Cbar, Dbar, mu) of the inverse of a SISO (A, B, C, D) system.

    D counts as nonzero (mu = 0) when |D| > tol ||C|| ||B||, the scale of the first Markov
    parameter C B; otherwise mu >= 1 is the first k with C A^(k-1) B != 0.

    Raises
    ------
    RelativeDegreeError
        If D = 0 and C A^(k-1) B = 0 (relative to ||C|| ||A||^(k-1) ||B||) for all k <= n.
    """
    A = np.atleast_2d(np.asarray(A, dtype=np.float64))
    B = np.asarray(B, dtype=np.float64).reshape(-1, 1)
    C = np.asarray(C, dtype=np.float64).reshape(1, -1)
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n:
        raise ValueError(f"inconsistent shapes A{A.shape}, B{B.shape}, C{C.shape}")
    D = float(D)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C)) and np.isfinite(D)):
        raise InversionError("model matrices must be finite")
    CAk = C.copy()
    scale = np.linalg.norm(C) * np.linalg.norm(B)
    if abs(D) > tol * scale:  # relative degree 0: u = (y - C x) / D
        return A - B @ C / D, B / D, -C / D, 1.0 / D, 0
    for mu in range(1, n + 1):
        d = float((CAk @ B)[0, 0])
        if abs(d) > tol * max(scale, 1e-300):
            CAmu = CAk @ A
            return A - B @ CAmu / d, B / d, -CAmu / d, 1.0 / d, mu
        CAk = CAk @ A
        scale *= max(np.linalg.norm(A, 2), 1e-300)
    raise RelativeDegreeError(f"C A^(k-1) B = 0 for k = 1..{n}: the output does not depend on the input")


class LtiStableInverse(LiftedMap):
    """Stable lifted inverse y_l -> u_l of an LTI SISO model.

    Parameters
    ----------
    A, B, C : array_like
        Model matrices, any consistent units.
    n_samples : int
        Samples per trial n.
    terminal : {"beyond", "at"}
        Zero terminal of the unstable modes one step after the last lifted index (Ch. 4,
        eq. 4.44) or at it (Ch. 5, Sec. 5.3.2); extraction A41.
    zero_initial : bool
        Force the whole inverse state to 0 at k = 0 (Ch. 4, A20); otherwise only the stable
        modes start at 0 and u(0) sees the backward-computed unstable state (Ch. 5).
    D : float
        Feedthrough; nonzero makes the relative degree 0 (biproper model).
    """

    name = "LTI stable inverse"

    def __init__(self, A, B, C, n_samples: int, terminal: str = "beyond", zero_initial: bool = False,
                 D: float = 0.0):
        Abar, Bbar, Cbar, Dbar, mu = lti_inverse_system(A, B, C, D)
        super().__init__(Lifting(int(n_samples), mu))
        if terminal not in ("beyond", "at"):
            raise ValueError(f"terminal must be 'beyond' or 'at', got {terminal!r}")
        self.terminal, self.zero_initial = terminal, bool(zero_initial)
        self.dich = dichotomy(Abar)
        d = self.dich
        self._Bt = d.V_inv @ Bbar
        self._Ct = Cbar @ d.V
        self._Dbar = Dbar
        self._Au_inv = np.linalg.inv(d.A_u) if d.A_u.size else d.A_u

    def _solve(self, y):
        """Inverse for one (M,) or many (M, m) lifted outputs; returns u of the same shape."""
        Y = y.reshape(self.size, -1)
        M, ns, n = self.size, self.dich.n_stable, self.dich.A_tilde.shape[0]
        xt = np.zeros((M, n, Y.shape[1]))
        Bs, Bu = self._Bt[:ns], self._Bt[ns:]
        for k in range(1, M):  # eq. 4.40: stable modes forward from 0
            xt[k, :ns] = self.dich.A_s @ xt[k - 1, :ns] + Bs * Y[k - 1]
        last = M - 1 if self.terminal == "at" else M
        v = np.zeros((n - ns, Y.shape[1]))
        for k in range(min(last, M - 1), -1, -1):  # eq. 4.41: unstable modes backward
            if k < last:
                v = self._Au_inv @ (v - Bu * Y[k])
            xt[k, ns:] = v
        if self.zero_initial:
            xt[0] = 0.0
        u = (self._Ct @ xt)[:, 0, :] + self._Dbar * Y  # (M, 1, m) -> (M, m)
        return u.reshape(y.shape)

    def _value(self, y):
        return self._solve(y)

    def _jvp(self, y, v):
        return self._solve(v)

    def _vjp(self, y, w):
        """J^T w by the adjoint recursions of eq. 4.40-4.41, O(M)."""
        M, ns = self.size, self.dich.n_stable
        Cs, Cu = self._Ct[0, :ns], self._Ct[0, ns:]
        Bs, Bu = self._Bt[:ns, 0], self._Bt[ns:, 0]
        ws = w.copy()
        if self.zero_initial:
            ws[0] = 0.0  # the state at k = 0 is forced to 0: u(0) = Dbar y(0) only
        out = self._Dbar * w
        lam = np.zeros(ns)
        for j in range(M - 2, -1, -1):  # stable: lam(j) = A_s^T lam(j+1) + C_s^T w(j+1)
            lam = self.dich.A_s.T @ lam + Cs * ws[j + 1]
            out[j] += Bs @ lam
        last = M - 1 if self.terminal == "at" else M
        mu_ = np.zeros(Cu.size)
        for j in range(last):  # unstable: mu(j) = A_u^-T (mu(j-1) + C_u^T w(j))
            mu_ = self._Au_inv.T @ (mu_ + Cu * ws[j])
            out[j] -= Bu @ mu_
        return out

    def _jacobian(self, y):
        return self._solve(np.eye(self.size))
