"""Piecewise-affine (PWA) models, their explicit inverse and their stable inverse (Spiegel Ch. 5).

A time-varying SISO PWA model with state-based switching (eq. 5.1-5.5, A5.2-A5.5)

    x_{k+1} = A_q x_k + B_q u_k + F_{q,k},    y_k = C x_k + G_k,    q = location of x_k,
    delta_k = H(P x_k - beta)  (H(0) = 1),    q = the location whose signature set holds delta_k,

with global dynamical relative degree mu_g = 1 (C B_q != 0 in every location, Lemma 3) has
the explicit anticausal inverse of Cor. 5.2.1 (eq. 5.42-5.44)

    x_{k+1} = Abar_q x_k + Bbar_q y_{k+1} + Fbar_{q,k},   u_k = Cbar_q x_k + Dbar_q y_{k+1} + Gbar_{q,k}.

``PWAStableInverse`` solves it as a two-point boundary-value problem (Def. 5.3): a single
similarity transform T (x = T xt, ordered real Schur + Sylvester, extraction A18) splits the
inverse into stable modes run forward from xt_s(0) = 0 and unstable modes run backward from
xt_u(terminal) = 0 (Thm 5.3, eq. 5.59-5.61, switching on the stable modes, A5.10a), or, as an
option, with the location found by search in the backward pass (Thm 5.4, A5.10b).

The lifted maps follow ``ilc_core.nonlinear.LiftedMap``: the model maps the lifted input
u(0..M-1) to y(1..M), the inverse maps y(1..M) to u(0..M-1) (eq. 5.76-5.79). Jacobian-vector
and vector-Jacobian products reuse the location sequence of the evaluation point (the
selectors have zero derivative almost everywhere) and cost O(M); the switched recursions run
as one compiled C loop (:mod:`ilc_core.inversion.scan`), or without a compiler blockwise with
matrix products over each constant-location run (``lti_scan``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg as sla

from ilc_core.hybrid import logical_state, selector
from ilc_core.inversion.decouple import InversionError, dichotomy
from ilc_core.inversion.scan import switched_scan
from ilc_core.law import as_trial_vector
from ilc_core.nonlinear.compiled import COMPILE_FROM, BufferedFunction, compiled
from ilc_core.nonlinear.lifted import LiftedMap
from ilc_core.nonlinear.lifting import Lifting


class PWAInverseError(InversionError):
    """The PWA model or its inverse violates an assumption of Ch. 5 (the message names it)."""


# --- linear recursions -----------------------------------------------------------------------

_BLOCK = 32  # block length of lti_scan; runs shorter than this are stepped one by one


def _scan_kernel(A: np.ndarray, L: int):
    """Powers A^1..A^L (L, n, n) and the block Toeplitz kernel K[(i,a),(j,b)] = (A^{i-j})_{ab}, j <= i."""
    n = A.shape[0]
    powers = np.empty((L + 1, n, n))
    powers[0] = np.eye(n)
    for i in range(1, L + 1):
        powers[i] = A @ powers[i - 1]
    lag = np.subtract.outer(np.arange(L), np.arange(L))                   # i - j
    kernel = powers[np.clip(lag, 0, L)] * (lag >= 0)[:, :, None, None]     # (i, j, a, b)
    return powers[1:], kernel.transpose(0, 2, 1, 3).reshape(L * n, L * n)


def lti_scan(A, g, x0=None, kernel=None) -> np.ndarray:
    """States of x_{k+1} = A x_k + g_k, k = 0..K-1, as an array (K+1, n, ...) holding x_0..x_K.

    ``g`` has shape (K, n) or (K, n, m) (m right-hand sides at once). The recursion is
    evaluated in blocks of ``_BLOCK`` steps: the within-block response is one matrix product
    for all blocks, and only the block-boundary states are stepped sequentially, so the
    cost is O(K n^2 _BLOCK) flops with K / _BLOCK Python steps. Exact up to rounding; the
    caller must ensure the recursion is stable in the direction it is run.
    """
    A = np.asarray(A, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    squeeze = g.ndim == 2
    if squeeze:
        g = g[:, :, None]
    K, n, m = g.shape
    x0 = np.zeros((n, m)) if x0 is None else np.asarray(x0, dtype=np.float64).reshape(n, m)
    out = np.empty((K + 1, n, m))
    out[0] = x0
    if K == 0:
        return out[:, :, 0] if squeeze else out
    if K < _BLOCK:
        x = x0
        for k in range(K):
            x = A @ x + g[k]
            out[k + 1] = x
        return out[:, :, 0] if squeeze else out
    L = _BLOCK
    powers, kern = kernel if kernel is not None else _scan_kernel(A, L)
    nb = -(-K // L)
    gp = np.zeros((nb * L, n, m))
    gp[:K] = g
    gb = gp.reshape(nb, L * n, m)
    # within-block response to g with zero block-initial state: s[b, i] = sum_{j<=i} A^{i-j} g[bL+j]
    s = (kern @ gb).reshape(nb, L, n, m)
    bound = np.empty((nb + 1, n, m))
    bound[0] = x0
    AL = powers[L - 1]
    for b in range(nb):
        bound[b + 1] = AL @ bound[b] + s[b, L - 1]
    # x[bL + i + 1] = A^{i+1} x[bL] + s[b, i]
    states = np.einsum("iab,kbm->kiam", powers, bound[:-1]) + s
    out[1:] = states.reshape(nb * L, n, m)[:K]
    return out[:, :, 0] if squeeze else out


class _SwitchedScanner:
    """x_{k+1} = A_{q_k} x_k + g_k for a known location sequence q_k (one lti_scan per run).

    Locations whose matrices are equal (exactly, or within ``tol`` relative as judged by
    :func:`_same`) share one matrix, so a switch between them does not split the run.
    """

    def __init__(self, A_by_location: np.ndarray, tol: float | None = None):
        self.A = np.asarray(A_by_location, dtype=np.float64)
        self._kernels: dict[int, tuple] = {}
        self.representative = np.arange(self.A.shape[0])  # location -> the location whose matrix it uses
        for q in range(1, self.A.shape[0]):
            for p in range(q):
                pair = self.A[[p, q]]
                if self.representative[p] == p and (np.array_equal(pair[0], pair[1]) if tol is None
                                                     else _same(pair, tol)):
                    self.representative[q] = p
                    break

    def kernel(self, q: int):
        if q not in self._kernels:
            self._kernels[q] = _scan_kernel(self.A[q], _BLOCK)
        return self._kernels[q]

    def run(self, q_seq: np.ndarray, g: np.ndarray, x0=None) -> np.ndarray:
        """States x_0..x_K (one C loop where compiled, else one blocked ``lti_scan`` per constant run)."""
        K = q_seq.size
        rep = self.representative[q_seq]
        fast = switched_scan(self.A, rep, g, x0)
        if fast is not None:
            return fast
        g = np.asarray(g, dtype=np.float64)
        out = np.empty((K + 1,) + g.shape[1:])
        out[0] = 0.0 if x0 is None else x0
        starts = np.flatnonzero(np.r_[True, rep[1:] != rep[:-1]])
        ends = np.r_[starts[1:], K]
        for a, b in zip(starts, ends):
            q = int(rep[a])
            kern = self.kernel(q) if b - a >= _BLOCK else None
            out[a : b + 1] = lti_scan(self.A[q], g[a:b], out[a], kern)
        return out


# --- the model -------------------------------------------------------------------------------


@dataclass
class PWAModel:
    """A SISO PWA model with location-independent output (A5.5) and state-based switching (A5.3).

    Parameters
    ----------
    A : array (Q, n, n)
        State matrix per location.
    B : array (Q, n)
        Input vector per location.
    C : array (n,)
        Output row, the same in every location (A5.5).
    F : array (Q, K, n)
        Affine term per location and step k = 0..K-1 (K steps per trial).
    P : array (p, n), beta : array (p,)
        Switching hyperplanes: delta_k = H(P x_k - beta), H(0) = 1 (eq. 5.5).
    signatures : sequence of sequences of 0/1 tuples
        ``signatures[q]`` is the signature set Delta*_q of location q (eq. 5.4); signatures
        listed for no location are unreachable and raise PWAInverseError if met.
    G : array (K+1,), optional
        Output offset G_k, k = 0..K (location-independent, A5.5); default zero.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    F: np.ndarray
    P: np.ndarray
    beta: np.ndarray
    signatures: tuple
    G: np.ndarray | None = None
    _table: dict = field(init=False, repr=False)
    _simulator: object = field(init=False, repr=False, default=None)

    def __post_init__(self):
        self.A = np.asarray(self.A, dtype=np.float64)
        self.B = np.asarray(self.B, dtype=np.float64)
        self.C = np.asarray(self.C, dtype=np.float64).ravel()
        self.F = np.asarray(self.F, dtype=np.float64)
        self.P = np.atleast_2d(np.asarray(self.P, dtype=np.float64))
        self.beta = np.asarray(self.beta, dtype=np.float64).ravel()
        nq, n = self.A.shape[0], self.C.size
        if self.A.shape != (nq, n, n) or self.B.shape != (nq, n):
            raise PWAInverseError(f"PWA model: A {self.A.shape} and B {self.B.shape} must be ({nq}, {n}, {n}) and "
                                  f"({nq}, {n})")
        if self.F.ndim != 3 or self.F.shape[0] != nq or self.F.shape[2] != n:
            raise PWAInverseError(f"PWA model: F {self.F.shape} must be ({nq}, K, {n})")
        if self.P.shape[1] != n or self.beta.size != self.P.shape[0]:
            raise PWAInverseError(f"PWA model: P {self.P.shape} and beta {self.beta.shape} do not fit {n} states")
        if len(self.signatures) != nq:
            raise PWAInverseError(f"PWA model: {len(self.signatures)} signature sets for {nq} locations")
        self.G = np.zeros(self.steps + 1) if self.G is None else np.asarray(self.G, dtype=np.float64).ravel()
        if self.G.size != self.steps + 1:
            raise PWAInverseError(f"PWA model: G has {self.G.size} samples, expected {self.steps + 1}")
        arrays = {"A": self.A, "B": self.B, "C": self.C, "F": self.F, "P": self.P, "beta": self.beta, "G": self.G}
        for name, arr in arrays.items():
            if not np.all(np.isfinite(arr)):
                raise PWAInverseError(f"PWA model: {name} is not finite (A5.7 needs bounded matrices)")
        self._table = {}
        p = self.beta.size
        if p > 20:
            raise PWAInverseError(f"PWA model: {p} switching hyperplanes, at most 20 supported")
        for q, sigs in enumerate(self.signatures):
            for sig in sigs:
                sig = tuple(int(s) for s in sig)
                if len(sig) != p or any(s not in (0, 1) for s in sig):
                    raise PWAInverseError(f"PWA model: signature {sig} of location {q} is not a 0/1 tuple of "
                                          f"length {p}")
                if sig in self._table:
                    raise PWAInverseError(f"PWA model: signature {sig} belongs to locations {self._table[sig]} and {q}")
                self._table[sig] = q
        self._code = np.full(2**p, -1, dtype=np.int64)  # location of each signature, read as a binary number
        for sig, q in self._table.items():
            self._code[int("".join(map(str, sig)) or "0", 2)] = q
        self._weights = 2 ** np.arange(p - 1, -1, -1)
        self._F_steps = np.ascontiguousarray(self.F.transpose(1, 0, 2).reshape(-1, nq * n))  # row k: F_{q,k}, q-major
        self._simulator = None

    @property
    def n_locations(self) -> int:
        return self.A.shape[0]

    @property
    def n_states(self) -> int:
        return self.C.size

    @property
    def steps(self) -> int:
        """K, the number of steps of one trial (the lifted length)."""
        return self.F.shape[1]

    def locations_of(self, z: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
        """Location index of each row of z (states, or transformed states with ``P`` given), eq. 5.3-5.5."""
        P = self.P if P is None else P
        delta = (np.atleast_2d(z) @ P.T - self.beta) >= 0.0  # H(0) = 1 (eq. 3.4, A14)
        q = self._code[delta.astype(np.int64) @ self._weights]
        bad = np.flatnonzero(q < 0)
        if bad.size:
            sig = tuple(int(d) for d in delta[bad[0]])
            raise PWAInverseError(f"PWA model: signature {sig} at k={bad[0]} belongs to no location (eq. 5.4)")
        return q

    def location(self, x: np.ndarray, P: np.ndarray | None = None) -> int:
        """Location of one state (or transformed state with ``P`` given)."""
        P = self.P if P is None else P
        code = int(((P @ x - self.beta) >= 0.0) @ self._weights)
        q = int(self._code[code])
        if q < 0:
            raise PWAInverseError(f"PWA model: signature of state {x} belongs to no location (eq. 5.4)")
        return q

    def simulate(self, u, x0=None):
        """States x_0..x_K, outputs y_0..y_K and locations q_0..q_{K-1} for the input u_0..u_{K-1}.

        One pass of the closed-form step (eq. 5.2-5.5 as Thm 3.1's selector sum, ilc_core.hybrid),
        compiled to C for K >= COMPILE_FROM where a compiler is found (the CasADi VM otherwise).
        """
        u = as_trial_vector("PWA model input", u, self.steps)
        x0 = np.zeros(self.n_states) if x0 is None else np.asarray(x0, dtype=np.float64).ravel()
        if self._simulator is None:
            self._simulator = BufferedFunction(_closed_form_simulator(self))
        X, loc = self._simulator(x0, u, self._F_steps)
        x = np.vstack([x0[None, :], X.reshape(self.steps, self.n_states)])
        q = np.rint(loc).astype(np.int64)
        bad = np.flatnonzero(q < 0)
        if bad.size:
            sig = tuple(int(d) for d in (self.P @ x[bad[0]] - self.beta) >= 0.0)
            raise PWAInverseError(f"PWA model: signature {sig} at k={bad[0]} belongs to no location (eq. 5.4)")
        return x, x @ self.C + self.G, q


def _closed_form_simulator(model: PWAModel) -> ca.Function:
    """(x_0, u (1, K), F (Q n, K)) -> (x_1..x_K (n, K), q_0..q_{K-1} (1, K)); q = -1 where no location holds.

    Column k of F is F_{q,k} stacked over q (``PWAModel._F_steps`` holds it row-wise, CasADi's order).
    """
    n, nq = model.n_states, model.n_locations
    x, u, f = ca.SX.sym("x", n), ca.SX.sym("u"), ca.SX.sym("f", nq * n)
    delta = logical_state(model.P, model.beta, x)                          # eq. 5.5, H(0) = 1
    sigs = [[list(s) for s in model.signatures[q]] for q in range(nq)]
    K_q = [selector(delta, s) if s else ca.SX(0) for s in sigs]            # eq. 5.4
    x_next = sum((ca.mtimes(ca.DM(model.A[q]), x) + ca.DM(model.B[q]) * u + f[q * n:(q + 1) * n]) * K_q[q]
                 for q in range(nq))                                       # eq. 5.2-5.3
    loc = sum((q + 1) * K_q[q] for q in range(nq)) - 1
    sim = ca.Function("pwa_step", [x, u, f], [x_next, loc]).mapaccum("pwa_simulate", model.steps)
    fast = compiled(sim) if model.steps >= COMPILE_FROM else None
    return sim if fast is None else fast


class PWALiftedModel(LiftedMap):
    """The lifted model u(0..K-1) -> y(1..K) of a PWA model with mu_g = 1 (eq. 5.83, 3.11).

    ``jvp`` and ``vjp`` are the lifted linearisation along the location sequence of the
    evaluation point (eq. 4.13-4.18), each one O(K) pass (gradient ILC, eq. 4.47 / 5.82).
    """

    name = "PWA lifted model"

    def __init__(self, model: PWAModel):
        super().__init__(Lifting(model.steps + 1, 1))
        self.model = model
        self._fwd = _SwitchedScanner(model.A)
        self._adj = _SwitchedScanner(np.transpose(model.A, (0, 2, 1)))
        self._cache = (None, None)

    def _locations(self, u):
        if self._cache[0] is None or not np.array_equal(self._cache[0], u):
            self._cache = (u.copy(), self.model.simulate(u)[2])
        return self._cache[1]

    def _value(self, u):
        x, y, q = self.model.simulate(u)
        self._cache = (u.copy(), q)
        return y[1:]

    def _jvp(self, u, v):
        q = self._locations(u)
        dx = self._fwd.run(q, self.model.B[q] * v[:, None])
        return dx[1:] @ self.model.C

    def _vjp(self, u, w):
        # adjoint of dx_{k+1} = A_k dx_k + B_k v_k, dy_{k+1} = C dx_{k+1}: lam_k = A_k^T lam_{k+1} + C w_k
        q = self._locations(u)
        m = self.model
        rev = q[::-1]
        # lam_{k} (k = K..1): lam_K = C w_{K-1}; lam_k = A_k^T lam_{k+1} + C w_{k-1}
        g = np.outer(w[::-1], m.C)  # C w_{k-1} in reverse order, k = K..1
        lam = np.empty((q.size, m.n_states))
        lam[0] = g[0]
        if q.size > 1:
            lam[1:] = self._adj.run(rev[:-1], g[1:], g[0])[1:]
        lam = lam[::-1]  # lam[k-1] = lambda_k, k = 1..K
        return np.einsum("kn,kn->k", m.B[q], lam)

    def _jacobian(self, u):
        q = self._locations(u)
        Bq, C = self.model.B[q], self.model.C

        def directions(E):
            return np.einsum("kjm,j->km", self._fwd.run(q, Bq[:, :, None] * E[:, None, :])[1:], C)

        return _columns(self.size, directions)


def _columns(size: int, directions, block: int = 128) -> np.ndarray:
    """Dense Jacobian from blocks of unit directions: ``directions(E)`` maps (size, m) -> (size, m).

    Blocks bound the working memory to O(size * block) on top of the size x size result.
    """
    J = np.empty((size, size))
    for a in range(0, size, block):
        b = min(size, a + block)
        E = np.zeros((size, b - a))
        E[np.arange(a, b), np.arange(b - a)] = 1.0
        J[:, a:b] = directions(E)
    return J


# --- decoupling --------------------------------------------------------------------------------


def decoupling_transform(Abar: np.ndarray, margin: float = 1e-9):
    """T with T^{-1} Abar T = diag(A_s, A_u), |eig(A_s)| < 1 < |eig(A_u)| (eq. 5.53, A18).

    T is the V of :func:`ilc_core.inversion.decouple.dichotomy` (ordered real Schur +
    Sylvester). Returns (T, n_s). Raises PWAInverseError for an eigenvalue on the unit circle.
    """
    try:
        d = dichotomy(Abar, margin)
    except InversionError as exc:
        raise PWAInverseError(str(exc)) from exc
    return d.V, d.n_stable


# --- the inverse --------------------------------------------------------------------------------


class PWAExplicitInverse:
    """Cor. 5.2.1: the explicit anticausal inverse of a PWA model with mu_g = 1 (eq. 5.42-5.44).

    Attributes Abar (Q,n,n), Bbar (Q,n), Cbar (Q,n), Dbar (Q,), Fbar (Q,K,n), Gbar (Q,K).
    """

    def __init__(self, model: PWAModel, rel_tol: float = 1e-12):
        self.model = m = model
        cb = m.B @ m.C
        scale = np.linalg.norm(m.B, axis=1) * np.linalg.norm(m.C)
        bad = np.flatnonzero(np.abs(cb) <= rel_tol * np.maximum(scale, np.finfo(float).tiny))
        if bad.size:
            raise PWAInverseError(f"C B = 0 in location(s) {bad.tolist()}: the global dynamical relative degree is "
                                  "not 1, Cor. 5.2.1 does not apply (Lemma 3, A5.4)")
        self.Dbar = 1.0 / cb                                              # (C B_q)^{-1}
        self.Cbar = -self.Dbar[:, None] * np.einsum("n,qnm->qm", m.C, m.A)  # -Dbar C A_q
        self.Abar = m.A + np.einsum("qn,qm->qnm", m.B, self.Cbar)         # A_q + B_q Cbar_q
        self.Bbar = m.B * self.Dbar[:, None]                              # B_q Dbar_q
        self.Gbar = -self.Dbar[:, None] * (m.F @ m.C + m.G[None, 1:])     # -Dbar (C F_q,k + G_{k+1})
        self.Fbar = m.F + m.B[:, None, :] * self.Gbar[:, :, None]          # F_q,k + B_q Gbar_q,k
        for name in ("Abar", "Bbar", "Cbar", "Dbar", "Fbar", "Gbar"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise PWAInverseError(f"inverse matrix {name} is not finite (A5.7)")

    def conventional(self, y) -> np.ndarray:
        """u(0..K-1) from y(1..K) by running the inverse forward from x_0 = 0 (eq. 5.42-5.43).

        Unbounded for a non-minimum-phase model: shows why stable inversion is needed.
        """
        m = self.model
        y = as_trial_vector("output y", y, m.steps)
        x, u = np.zeros(m.n_states), np.empty(m.steps)
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(m.steps):
                q = m.location(x) if np.all(np.isfinite(x)) else 0
                u[k] = self.Cbar[q] @ x + self.Dbar[q] * y[k] + self.Gbar[q, k]
                x = self.Abar[q] @ x + self.Bbar[q] * y[k] + self.Fbar[q, k]
        return u


def _same(stack: np.ndarray, tol: float) -> bool:
    return bool(np.all(np.abs(stack - stack[:1]) <= tol * max(1.0, float(np.max(np.abs(stack))))))


class PWAStableInverse(LiftedMap):
    """The lifted stable inverse y(1..K) -> u(0..K-1) of a PWA model (Thm 5.3 / Thm 5.4, eq. 5.79).

    Parameters
    ----------
    model : PWAModel
        With mu_g = 1 (Cor. 5.2.1).
    switching : {"stable", "unstable"}
        "stable": Thm 5.3, the location is a function of the stable modes (A5.10a), found in
        the forward pass. "unstable": Thm 5.4, the location depends on the unstable modes
        (A5.10b) and is searched in the backward pass, nearest candidate first (§5.3.2).
    terminal : {"last", "beyond"}
        Index of the zero terminal condition of the unstable modes: "last" puts
        xt_u(K-1) = 0 (Ch. 5, §5.3.2), "beyond" puts xt_u(K) = 0 (Ch. 4, eq. 4.44; A41).
    tol : float
        Relative tolerance of the structural checks (decoupling, A5.10).

    Raises
    ------
    PWAInverseError
        When mu_g != 1, an inverse matrix is unbounded (A5.7), the affine terms do not vanish
        at the trial ends (A5.8), no single T decouples every location or a mode set is not
        uniformly stable (A5.9), or the switching depends on the wrong modes (A5.10a/b).
    """

    name = "PWA stable inverse"

    def __init__(self, model: PWAModel, switching: str = "stable", terminal: str = "last", tol: float = 1e-8):
        super().__init__(Lifting(model.steps + 1, 1))
        if switching not in ("stable", "unstable"):
            raise PWAInverseError(f"switching must be 'stable' (Thm 5.3) or 'unstable' (Thm 5.4), got {switching!r}")
        if terminal not in ("last", "beyond"):
            raise PWAInverseError(f"terminal must be 'last' or 'beyond', got {terminal!r}")
        self.model, self.switching, self.terminal = model, switching, terminal
        self.explicit = inv = PWAExplicitInverse(model)
        self._check_a58(inv, tol)
        self.T, self.n_s = decoupling_transform(inv.Abar[0])
        self.Tinv = np.linalg.inv(self.T)
        s, n = self.n_s, model.n_states
        At = self.Tinv @ inv.Abar @ self.T                        # (Q, n, n), block diagonal (5.53)
        coupling = max(np.max(np.abs(At[:, :s, s:]), initial=0.0), np.max(np.abs(At[:, s:, :s]), initial=0.0))
        if coupling > tol * max(1.0, np.max(np.abs(At))):
            raise PWAInverseError(f"no single transform decouples every location: coupling {coupling:.3g} after the "
                                  "location-1 transform (A5.9)")
        self.As, self.Au = At[:, :s, :s], At[:, s:, s:]
        self._check_a59(tol)
        self.Bs, self.Bu = (inv.Bbar @ self.Tinv.T)[:, :s], (inv.Bbar @ self.Tinv.T)[:, s:]
        Ft = inv.Fbar @ self.Tinv.T                                # (Q, K, n)
        self.Fs, self.Fu = Ft[:, :, :s], Ft[:, :, s:]
        self.Ct = inv.Cbar @ self.T                                # Cbar_q T (Q, n)
        PT = model.P @ self.T
        self.Ps, self.Pu = PT[:, :s], PT[:, s:]
        pscale = max(1.0, float(np.max(np.abs(PT))))
        if switching == "stable" and n - s and np.max(np.abs(self.Pu)) > tol * pscale:
            raise PWAInverseError("switching depends on unstable modes (P T has nonzero unstable columns): A5.10a "
                                  "fails, Thm 5.3 does not apply; try switching='unstable' (Thm 5.4)")
        if switching == "unstable" and s and np.max(np.abs(self.Ps)) > tol * pscale:
            raise PWAInverseError("switching depends on stable modes (P T has nonzero stable columns): A5.10b fails, "
                                  "Thm 5.4 does not apply; try switching='stable' (Thm 5.3)")
        self.Au_inv = np.linalg.inv(self.Au)
        # stable blocks and forcing equal in every location: the forward pass needs no locations
        self.location_independent = all(_same(arr, tol) for arr in (self.As, self.Bs, self.Fs))
        self._fwd = _SwitchedScanner(self.As, tol)  # blocks equal to round-off: one run (A5.9 checked above)
        self._bwd = _SwitchedScanner(self.Au_inv, tol)
        self._cache = (None, None)

    # --- assumption checks ----------------------------------------------------------------
    @staticmethod
    def _check_a58(inv: PWAExplicitInverse, tol: float):
        for name, arr in (("Fbar", inv.Fbar), ("Gbar", inv.Gbar)):
            scale = max(1.0, float(np.max(np.abs(arr))))
            edge = max(float(np.max(np.abs(arr[:, 0]))), float(np.max(np.abs(arr[:, -1]))))
            if edge > 1e-6 * scale:
                raise PWAInverseError(f"{name} is {edge:.3g} at a trial end: A5.8 needs it to vanish there (pad the "
                                      "reference with leading and trailing zeros)")

    def _check_a59(self, tol: float):
        for label, blocks, inside in (("stable", self.As, True), ("unstable", self.Au, False)):
            if blocks.shape[1] == 0:
                continue
            for q, blk in enumerate(blocks):
                rad = np.abs(np.linalg.eigvals(blk))
                if (inside and np.any(rad >= 1.0)) or (not inside and np.any(rad <= 1.0)):
                    raise PWAInverseError(f"{label} modes of location {q} have |eig| {rad}: A5.9 fails")
            if not _same(blocks, tol):
                self._check_common_lyapunov(label, blocks if inside else np.linalg.inv(blocks))

    @staticmethod
    def _check_common_lyapunov(label: str, blocks: np.ndarray):
        """Sufficient GUAS test of the switched free system (5.54): a common quadratic Lyapunov
        function from the location-1 Lyapunov equation."""
        Pl = sla.solve_discrete_lyapunov(blocks[0].T, np.eye(blocks.shape[1]))
        for q, blk in enumerate(blocks):
            if np.max(np.linalg.eigvalsh(blk.T @ Pl @ blk - Pl)) >= 0:
                raise PWAInverseError(f"cannot certify uniform stability of the switched {label} modes (location {q} "
                                      "breaks the common Lyapunov function): A5.9 not verified")

    # --- evaluation ----------------------------------------------------------------------
    def trajectories(self, y):
        """Stable and unstable mode trajectories xt_s, xt_u (K, .), locations q (K,) for lifted y."""
        y = as_trial_vector("inverse argument y", y, self.size)
        if self.switching == "stable":
            return self._thm53(y)
        return self._thm54(y)

    def _backward(self, q, y, k_end):
        """xt_u by eq. 5.61 for steps k_end-1..0 (zero at k_end), with q known."""
        K = self.size
        g = -np.einsum("kab,kb->ka", self.Au_inv[q[:k_end]],
                       self.Bu[q[:k_end]] * y[:k_end, None] + self.Fu[q[:k_end], np.arange(k_end)])
        rev = self._bwd.run(q[:k_end][::-1], g[::-1])[::-1]      # rev[k] = xt_u(k), k = 0..k_end
        xu = np.zeros((K, self.Au.shape[1]))
        xu[: min(K, k_end + 1)] = rev[: min(K, k_end + 1)]
        return xu

    def _forward53(self, y):
        """Stable modes xt_s (K, n_s) and locations q (K,) of Thm 5.3 (eq. 5.59-5.60): the forward pass."""
        K, s = self.size, self.n_s
        m = self.model
        if self.location_independent:
            xs = self._fwd.run(np.zeros(K, dtype=np.int64), self.Bs[0] * y[:, None] + self.Fs[0])[:K]
            return xs, m.locations_of(xs, self.Ps)                 # eq. 5.59
        xs, q = np.zeros((K, s)), np.empty(K, dtype=np.int64)
        for k in range(K):
            q[k] = m.location(xs[k], self.Ps)
            if k + 1 < K:
                xs[k + 1] = self.As[q[k]] @ xs[k] + self.Bs[q[k]] * y[k] + self.Fs[q[k], k]   # eq. 5.60
        return xs, q

    def _thm53(self, y):
        xs, q = self._forward53(y)
        k_end = self.size - 1 if self.terminal == "last" else self.size
        return xs, self._backward(q, y, k_end), q

    def _thm54(self, y):
        K, nu = self.size, self.Au.shape[1]
        m = self.model
        k_end = K - 1 if self.terminal == "last" else K
        xu = np.zeros((K + 1, nu))
        q = np.empty(K, dtype=np.int64)
        if k_end == K - 1:
            q[K - 1] = m.location(xu[K - 1], self.Pu)
        prev = q[K - 1] if k_end == K - 1 else m.location(xu[K], self.Pu)
        for k in range(k_end - 1, -1, -1):
            best = None
            order = [prev] + [c for c in range(m.n_locations) if c != prev]   # nearest location first (§5.3.2)
            for c in order:
                cand = self.Au_inv[c] @ (xu[k + 1] - self.Bu[c] * y[k] - self.Fu[c, k])     # eq. 5.63
                if m.location(cand, self.Pu) != c:
                    continue
                cost = float(np.linalg.norm(xu[k + 1] - cand))
                if best is None or cost < best[0]:
                    best = (cost, c, cand)
            if best is None:
                raise PWAInverseError(f"Thm 5.4: no location admits a solution of eq. 5.61 at k={k} (A5.10b fails)")
            _, q[k], xu[k] = best
            prev = q[k]
        xs = self._fwd.run(q[: K - 1], self.Bs[q[: K - 1]] * y[: K - 1, None] + self.Fs[q[: K - 1], np.arange(K - 1)])
        return xs, xu[:K], q

    def _locations(self, y):
        """Location sequence of y; Thm 5.3 needs only the forward pass for it (the backward pass is skipped)."""
        if self._cache[0] is None or not np.array_equal(self._cache[0], y):
            q = self._forward53(y)[1] if self.switching == "stable" else self.trajectories(y)[2]
            self._cache = (y.copy(), q)
        return self._cache[1]

    def _value(self, y):
        xs, xu, q = self.trajectories(y)
        self._cache = (y.copy(), q)
        inv = self.explicit
        xt = np.hstack([xs, xu])
        return np.einsum("kn,kn->k", self.Ct[q], xt) + inv.Dbar[q] * y + inv.Gbar[q, np.arange(self.size)]  # 5.79

    def _linear(self, q, v):
        """d u for direction(s) v (K,) or (K, m) along the fixed location sequence q."""
        K = self.size
        V = v if v.ndim == 2 else v[:, None]
        dxs = self._fwd.run(q[: K - 1], self.Bs[q[: K - 1]][:, :, None] * V[: K - 1, None, :])
        k_end = K - 1 if self.terminal == "last" else K
        g = -np.einsum("kab,kbm->kam", self.Au_inv[q[:k_end]], self.Bu[q[:k_end]][:, :, None] * V[:k_end, None, :])
        rev = self._bwd.run(q[:k_end][::-1], g[::-1])[::-1]
        dxu = np.zeros((K, self.Au.shape[1], V.shape[1]))
        dxu[: min(K, k_end + 1)] = rev[: min(K, k_end + 1)]
        dxt = np.concatenate([dxs, dxu], axis=1)
        du = np.einsum("kn,knm->km", self.Ct[q], dxt) + self.explicit.Dbar[q][:, None] * V
        return du if v.ndim == 2 else du[:, 0]

    def _jvp(self, y, v):
        return self._linear(self._locations(y), v)

    def _jacobian(self, y):
        q = self._locations(y)
        return _columns(self.size, lambda E: self._linear(q, E))
