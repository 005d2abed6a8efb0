"""Nonlinear stable inversion by finite-horizon Picard iteration (Spiegel Sec. 4.3).

The inverse of a normal-form model (eq. 4.1) with relative degree mu is (eq. 4.5)

    eta(k+1) = f_eta(eta(k), Y(k), p(k)),   u(k) = f_u(eta(k), Y(k), p(k)),

with the output preview Y(k) = [y(k), ..., y(k+mu)] (extraction A15) and known per-step
parameters p(k). With A = d f_eta / d eta at (0, Y_dagger, p(0)) (eq. 4.8) decoupled as
A_tilde = V^-1 A V = diag(A_s, A_u) (eq. 4.9, via :func:`dichotomy`), one Picard step of the
finite-horizon iteration (eq. 4.44) is, in its O(n) recursive form (extraction Sec. 2.5):

    w(j)   = f_tilde(eta_m(j), Y(j), p(j)) - A_tilde eta_m(j),       j = 0..M-1
    s(k)   = A_s s(k-1) + w_s(k-1),          s(0) = 0,               k = 1..M-1
    v(k)   = A_u^-1 (v(k+1) - w_u(k)),       v(M) = 0 (Ch. 4),        k = M-1..1
    eta_{m+1}(k) = [s(k); v(k)],  eta_{m+1}(0) = 0                   (A20)

starting from the warm start eta_0 (eq. 4.43: the feedback-only trajectory) and ending
with u(k) = f_u(V eta_{m_final}(k), Y(k), p(k)) (eq. 4.45, with eta = V eta_tilde, A17).
The whole chain is one CasADi graph in the lifted output y_l = y(mu..n-1), so the ILILC
learning matrix (eq. 4.19) is available as an O(n) JVP (Procedure 4.1, step 5).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.optimize as sopt

from ilc_core.inversion.decouple import InversionError, dichotomy
from ilc_core.nonlinear.lifted import CasadiLiftedMap, as_sx
from ilc_core.nonlinear.lifting import Lifting


def _linearisation(f_eta: ca.Function, n_eta: int, n_y: int, p0: np.ndarray) -> np.ndarray:
    """A of eq. 4.8 at eta = 0 and a preview Y_dagger with f_eta(0, Y_dagger, p0) = 0 (A19)."""
    eta, Y = ca.MX.sym("eta", n_eta), ca.MX.sym("Y", n_y)
    out = f_eta(eta, Y, ca.DM(p0))
    fun = ca.Function("f0", [Y], [ca.substitute(out, eta, ca.DM.zeros(n_eta))])
    y_dag = np.zeros(n_y)
    if np.linalg.norm(np.asarray(fun(y_dag))) > 1e-12:
        sol = sopt.least_squares(lambda v: np.asarray(fun(v)).ravel(), y_dag)
        if not sol.success or np.linalg.norm(sol.fun) > 1e-9:
            raise InversionError("no output preview Y with f_eta(0, Y, p(0)) = 0 (A4.2 / eq. 4.8)")
        y_dag = sol.x
    jac = ca.Function("A", [eta, Y], [ca.jacobian(out, eta)])
    return np.asarray(jac(np.zeros(n_eta), y_dag))


def _linear_scan(A: np.ndarray, W, reverse: bool):
    """Columns of x(k+1) = A x(k) + W(:, k) from x = 0 (a CasADi mapaccum), in scan order."""
    n, m = A.shape[0], W.shape[1]
    x, w = ca.MX.sym("x", n), ca.MX.sym("w", n)
    scan = as_sx(ca.Function("lin", [x, w], [ca.mtimes(ca.DM(A), x) + w])).mapaccum("scan", m)
    cols = list(range(m - 1, -1, -1)) if reverse else list(range(m))
    return scan(ca.DM.zeros(n), W[:, cols])


class PicardStableInverse(CasadiLiftedMap):
    """Stable lifted inverse y_l -> u_l of a nonlinear normal-form model (eq. 4.45).

    Parameters
    ----------
    f_eta : casadi.Function
        (eta[n_eta], Y[mu+1], p[n_p]) -> eta_next[n_eta]  (eq. 4.5a).
    f_u : casadi.Function
        (eta[n_eta], Y[mu+1], p[n_p]) -> u[1]  (eq. 4.5b, f^{mu-1} solved for u).
    n_samples : int
        Samples per trial n; the lifted length is M = n - mu.
    mu : int
        Relative degree (>= 1).
    params : array_like, shape (M, n_p), optional
        p(k) for k = 0..M-1.
    warm_start : array_like, shape (M, n_eta), optional
        eta_0(k) in the original coordinates (eq. 4.43); zeros (assumption Z2) if omitted.
    m_final : int
        Number of Picard iterations (Ch. 4 uses 1).
    terminal : {"beyond", "at"}
        Zero terminal of the unstable modes at index M (eq. 4.44) or M-1 (Ch. 5), A41.
    guard : casadi.Function, optional
        (eta[n_eta], Y[mu+1], p[n_p]) -> margin[1]; the inverse refuses (InversionError
        with ``guard_message``) any output whose trajectory has a margin <= 0 at some k.
    """

    name = "Picard stable inverse"

    def __init__(self, f_eta: ca.Function, f_u: ca.Function, n_samples: int, mu: int, params=None,
                 warm_start=None, m_final: int = 1, terminal: str = "beyond", guard: ca.Function | None = None,
                 guard_message: str = "inverse trajectory outside the model's valid range"):
        lifting = Lifting(int(n_samples), int(mu))
        if mu < 1:
            raise InversionError("Picard stable inversion needs relative degree mu >= 1")
        if m_final < 1:
            raise ValueError(f"m_final must be >= 1, got {m_final}")
        if terminal not in ("beyond", "at"):
            raise ValueError(f"terminal must be 'beyond' or 'at', got {terminal!r}")
        M, n_eta, n_p = lifting.size, f_eta.size1_in(0), f_eta.size1_in(2)
        params = np.zeros((M, n_p)) if params is None else np.asarray(params, dtype=np.float64)
        if params.shape != (M, n_p):
            raise ValueError(f"params must have shape ({M}, {n_p}), got {params.shape}")
        warm = np.zeros((M, n_eta)) if warm_start is None else np.asarray(warm_start, dtype=np.float64)
        if warm.shape != (M, n_eta) or not np.all(np.isfinite(warm)):
            raise ValueError(f"warm_start must be finite with shape ({M}, {n_eta})")
        self.dich = dichotomy(_linearisation(f_eta, n_eta, mu + 1, params[0]))
        self.m_final, self.terminal, self.guard_message = int(m_final), terminal, guard_message

        y_l = ca.MX.sym("y", M)
        preview = self._preview(y_l, mu, M)
        P = ca.DM(params.T)
        eta_t = ca.DM(self.dich.V_inv @ warm.T)
        eta_t[:, 0] = 0.0  # eta_(m)(0) = 0 for all m (eq. 4.44)
        for _ in range(self.m_final):
            eta_t = self._picard_step(f_eta, eta_t, preview, P)
        eta = ca.mtimes(ca.DM(self.dich.V), eta_t)
        u = as_sx(f_u).map(M)(eta, preview, P).T
        super().__init__(lifting, y_l, u, name=self.name)
        self._guarded = False
        if guard is not None:  # margins come out of the same evaluation as the value / JVP
            margin = as_sx(guard).map(M)(eta, preview, P)
            v = ca.MX.sym("v", M)
            self._functions.update(guard=ca.Function("guard", [y_l], [margin]),
                                   value_g=ca.Function("value_g", [y_l], [u, margin]),
                                   jvp_g=ca.Function("jvp_g", [y_l, v], [ca.jtimes(u, y_l, v), margin]))
            self._guarded = True

    @staticmethod
    def _preview(y_l, mu, M):
        """(mu+1) x M matrix of Y(k) = [y(k)..y(k+mu)], with y(k < mu) = 0 since x(0) = 0."""
        y_full = ca.vertcat(ca.MX.zeros(mu), y_l)
        return ca.vertcat(*[y_full[i : i + M].T for i in range(mu + 1)])

    def _picard_step(self, f_eta, eta_t, preview, P):
        """One finite-horizon Picard step, eq. 4.44 in recursive form."""
        d, M = self.dich, preview.shape[1]
        ns, n = d.n_stable, d.A_tilde.shape[0]
        V, V_inv = ca.DM(d.V), ca.DM(d.V_inv)
        eta_sym, Y, p = ca.MX.sym("e", n), ca.MX.sym("Y", preview.shape[0]), ca.MX.sym("p", P.shape[0])
        f_t = ca.Function("f_tilde", [eta_sym, Y, p],
                          [ca.mtimes(V_inv, f_eta(ca.mtimes(V, eta_sym), Y, p)) - ca.mtimes(ca.DM(d.A_tilde), eta_sym)])
        W = as_sx(f_t).map(M)(eta_t, preview, P)  # w(j), j = 0..M-1
        rows = []
        if ns:
            s = _linear_scan(d.A_s, W[:ns, : M - 1], reverse=False)  # s(1..M-1)
            rows.append(ca.horzcat(ca.MX.zeros(ns, 1), s))
        if n - ns:
            Au_inv = np.linalg.inv(d.A_u)
            first = M - 1 if self.terminal == "beyond" else M - 2  # last index with v != 0
            Wu = -ca.mtimes(ca.DM(Au_inv), W[ns:, 1 : first + 1])  # -A_u^-1 w_u(k), k = 1..first
            v_rev = _linear_scan(Au_inv, Wu, reverse=True) if first >= 1 else ca.MX.zeros(n - ns, 0)
            cols = [ca.MX.zeros(n - ns, 1)]
            if first >= 1:
                cols.append(v_rev[:, list(range(first - 1, -1, -1))])
            cols.extend([ca.MX.zeros(n - ns, 1)] * (M - 1 - first))
            rows.append(ca.horzcat(*cols))
        return ca.vertcat(*rows)

    def _check(self, y, margin=None):
        if not self._guarded:
            return
        margin = np.asarray(self._call("guard", y) if margin is None else margin).ravel()
        bad = np.flatnonzero(~(margin > 0.0))  # also catches NaN
        if bad.size:
            raise InversionError(f"{self.name}: {self.guard_message} (first at k={bad[0]})")

    def _value(self, y):
        if not self._guarded:
            return super()._value(y)
        u, margin = self._call("value_g", y)
        self._check(y, margin)
        return np.asarray(u).ravel()

    def _jvp(self, y, v):
        if not self._guarded:
            return super()._jvp(y, v)
        jv, margin = self._call("jvp_g", y, v)
        self._check(y, margin)
        return np.asarray(jv).ravel()

    def _vjp(self, y, w):
        self._check(y)
        return super()._vjp(y, w)

    def _jacobian(self, y):
        self._check(y)
        return super()._jacobian(y)
