"""Norm-optimal ILC with hard input and rate limits, solved as a sparse QP (Clarabel).

Per trial the cost is that of :mod:`ilc_core.laws.norm_optimal` (the model prediction
e_{j+1} = e_hat_j - P (u_{j+1} - u_j), aligned as in Bristow eq. 3):

    u_{j+1} = argmin  q_e ||z - P u||^2_W + r ||u||^2 + s ||u - u_j||^2,   z = e_hat_j + P u_j,
    subject to        lo <= u(k) <= hi,   |u(k+1) - u(k)| <= rate   (k inside the trial),

with W = diag(1 on the trial, 0 on the m-sample tail). P is never formed: the QP keeps the
states of the aligned realisation as variables (x(0) = 0, x(k+1) = A x(k) + B u(k),
y_hat(k) = C x(k) + D u(k)), so its Hessian is block diagonal and its constraint matrix banded
(O(N n^2) non-zeros). The solver and its KKT structure are built once, at construction; per
update only the linear term changes (``DefaultSolver.update(q=...)``).

Solver: the interior-point method Clarabel. OSQP (ADMM, warm-started, same formulation) was
measured first on the third-order axis of the tests: 25-50 iterations without an active rate
limit, but 15 000-18 000 iterations (4.6-5.5 s at N = 2000) once the rate limit is active on
long ramps, where Clarabel needs about 20 whatever is active (bench/bench_constrained.py:
0.14 s at N = 2000, 0.85 s at N = 10 000). An interior-point method is not warm-started, so the
law carries no solver state beyond the base law's.

Scaling (so that solver tolerances mean the same for micrometres and volts): the output is
divided by e_s = max|r| (1 when r = 0), the input by u_s = e_s / g with g = max|P(e^{j theta})|,
the cost by q_e e_s^2 + (r + s) u_s^2, every limit row by its bound, and the realisation is
balanced on the trial horizon (finite-horizon Gramians), which makes its states O(1) too.

Exact feasibility: the QP is solved with the limits tightened by ``margin`` (default 10x the
solver tolerance, relative to each limit's size), then :func:`enforce_limits` makes the result
exactly feasible in floating point by a forward pass (clip each sample into the box and the
rate bracket of its predecessor). With the tightened solution the pass changes nothing unless
the solver missed its tolerance; ``last_solve["correction"]`` reports how much it moved.
"""

from __future__ import annotations

import math
import time

import clarabel
import numpy as np
import scipy.sparse as sp

from ilc_core.law import Law, LawError
from ilc_core.laws.norm_optimal import check_problem
from ilc_core.lifted import LiftedLTI

_HSV_RTOL = 1e-9  # balanced states with Hankel singular value below this (relative) are dropped (non-minimal)
_ACCEPTED = {"Solved", "AlmostSolved"}


def check_limits(input_limits, rate_limit) -> tuple[float, float, float]:
    """(lo, hi, rate) as floats (rate = inf when None); LawError naming the bad limit."""
    try:
        lo, hi = (float(v) for v in input_limits)
        rate = math.inf if rate_limit is None else float(rate_limit)
    except (TypeError, ValueError):
        raise LawError(f"input limits {input_limits!r} must be two numbers (lo, hi) and the rate limit "
                       f"{rate_limit!r} a number or None") from None
    if math.isnan(lo) or math.isnan(hi) or not lo < hi:
        raise LawError(f"input limits (lo, hi) = ({lo}, {hi}) must satisfy lo < hi")
    if not rate > 0:
        raise LawError(f"rate limit must be > 0 [input units per sample], got {rate}")
    return lo, hi, rate


def enforce_limits(u, lo: float, hi: float, rate: float) -> np.ndarray:
    """An exactly feasible copy of u: lo <= v(k) <= hi and |v(k+1) - v(k)| <= rate in floating point.

    A forward pass, v(0) = clip(u(0)), v(k) = clip(u(k), [max(lo, v(k-1) - r'), min(hi, v(k-1) + r')]),
    with r' = rate less a few ulps of the largest |v|, so that the computed differences cannot
    round above ``rate``. Returns u unchanged (a copy) when it is already feasible.
    """
    v = np.clip(np.asarray(u, dtype=np.float64), lo, hi)
    if not math.isfinite(rate) or np.all(np.abs(np.diff(v)) <= rate):
        return v
    scale = max([float(np.max(np.abs(v)))] + [abs(b) for b in (lo, hi) if math.isfinite(b)])
    inner = rate - 4 * np.finfo(float).eps * (scale + rate)
    if not inner > 0:
        raise LawError(f"rate limit {rate:.6g} is below the floating-point resolution of inputs of size {scale:.6g}")
    for k in range(1, v.size):
        v[k] = min(max(v[k], lo, v[k - 1] - inner), hi, v[k - 1] + inner)
    return v


def _horizon_gramian(A: np.ndarray, BB: np.ndarray, n_samples: int) -> np.ndarray:
    """sum_{k < K} A^k BB A^kT for the first power of two K >= n_samples (doubling)."""
    W, Ak, k = BB.copy(), A.copy(), 1
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is checked by the caller
        while k < n_samples:
            W = W + Ak @ W @ Ak.T
            Ak, k = Ak @ Ak, 2 * k
        return 0.5 * (W + W.T)


def _psd_factor(W: np.ndarray) -> np.ndarray:
    """L with L L^T = W for a symmetric positive semi-definite W (negative round-off clipped)."""
    lam, U = np.linalg.eigh(W)
    return U * np.sqrt(np.clip(lam, 0.0, None))


def balanced_realisation(A, B, C, n_samples: int):
    """(A, B, C) balanced on the trial horizon (square-root method), non-minimal states dropped.

    The controllability and observability Gramians are summed over the trial (so marginally
    stable models balance too); the transformation leaves the Markov parameters unchanged.
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64).reshape(-1, 1)
    C = np.asarray(C, dtype=np.float64).reshape(1, -1)
    Wc, Wo = _horizon_gramian(A, B @ B.T, n_samples), _horizon_gramian(A.T, C.T @ C, n_samples)
    if not (np.all(np.isfinite(Wc)) and np.all(np.isfinite(Wo))):
        raise LawError(f"model poles {np.round(np.linalg.eigvals(A), 6).tolist()}: its states grow beyond "
                       f"floating point over {n_samples} samples; the constrained law needs a stable model")
    Lc, Lo = _psd_factor(Wc), _psd_factor(Wo)
    U, hsv, Vt = np.linalg.svd(Lo.T @ Lc)
    keep = hsv > _HSV_RTOL * hsv[0]
    root = 1.0 / np.sqrt(hsv[keep])
    T = (Lc @ Vt[keep].T) * root  # x = T x_b
    Ti = root[:, None] * (U[:, keep].T @ Lo.T)
    return Ti @ A @ T, Ti @ B, C @ T


class ConstrainedNormOptimalLaw(Law):
    """Norm-optimal ILC with input and rate limits (sparse QP, Clarabel).

    Parameters
    ----------
    reference : array_like
        r, length N [output units].
    model : LiftedLTI
        Control model with a state-space realisation (``LiftedLTI.from_transfer_function``).
    weight_error, weight_input, weight_change : float
        q_e, r, s >= 0 with r + s > 0 [1 / unit^2 of error, input, input change], as in NormOptimalLaw.
    input_limits : (float, float)
        (lo, hi) [input units]; +-inf for none.
    rate_limit : float, optional
        Largest |u(k+1) - u(k)| [input units per sample]; None for none.
    tolerance : float
        Clarabel's gap and feasibility tolerances on the scaled problem (the cost is O(1) there; an
        objective within ``tolerance`` puts u within about sqrt(tolerance / (r + s) u_s^2) of the optimum).
    margin : float, optional
        Relative tightening of the limits in the QP; default 10 * tolerance.
    """

    name = "constrained"

    def __init__(self, reference, model: LiftedLTI, weight_error: float = 1.0, weight_input: float = 0.0,
                 weight_change: float = 1e-2, input_limits=(-math.inf, math.inf), rate_limit: float | None = None,
                 tolerance: float = 1e-10, margin: float | None = None):
        super().__init__(reference)
        weights = check_problem(self.name, self.n_samples, model, (weight_error, weight_input, weight_change))
        if not 0 < tolerance < 1e-2:
            raise LawError(f"solver tolerance must be in (0, 1e-2), got {tolerance}")
        margin = 10 * tolerance if margin is None else float(margin)
        if not 0 <= margin < 0.5:
            raise LawError(f"limit margin must be in [0, 0.5), got {margin}")
        self.model = model
        self.weight_error, self.weight_input, self.weight_change = map(float, weights)
        self.lo, self.hi, self.rate = check_limits(input_limits, rate_limit)
        self.tolerance, self.margin = float(tolerance), margin
        self.last_solve: dict = {}
        self.message = ""
        self._scales()
        self._setup()

    # --- construction --------------------------------------------------------------------
    def _scales(self) -> None:
        peak = float(np.max(np.abs(np.fft.rfft(self.model.markov, 2 * self.n_samples))))
        if not peak > 0:
            raise LawError("model has a zero lifted response: nothing to learn")
        self.e_scale = float(np.max(np.abs(self.reference))) or 1.0
        self.u_scale = self.e_scale / peak
        effort = self.weight_input + self.weight_change
        self.c_scale = self.weight_error * self.e_scale ** 2 + effort * self.u_scale ** 2

    def _tightened(self) -> tuple[float, float, float]:
        """Limits of the QP: the box shrunk by margin * its size, the rate by margin * rate."""
        finite = [abs(b) for b in (self.lo, self.hi) if math.isfinite(b)]
        size = self.hi - self.lo if len(finite) == 2 else max(finite, default=0.0)
        delta = min(self.margin * max(size, self.u_scale), 0.25 * (self.hi - self.lo))
        return self.lo + delta, self.hi - delta, self.rate * (1.0 - self.margin)

    def _limit_rows(self, n: int, nx: int):
        """(G, h) of the inequalities G [u~; x~] <= h, each row scaled by its bound."""
        su, (lo, hi, rate) = self.u_scale, self._tightened()
        zeros = sp.csc_matrix((n, n * nx))
        rows, bounds = [], []
        for bound, sign in ((hi, 1.0), (lo, -1.0)):
            if math.isfinite(bound):
                scale = max(abs(bound), su) / su
                rows.append(sp.hstack([sp.identity(n) * (sign / scale), zeros]))
                bounds.append(np.full(n, sign * bound / su / scale))
        if math.isfinite(self.rate):
            diff = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n)) * (su / rate)
            rows += [sp.hstack([diff, zeros[: n - 1]]), sp.hstack([-diff, zeros[: n - 1]])]
            bounds += [np.ones(n - 1), np.ones(n - 1)]
        return rows, bounds

    def _setup(self) -> None:
        ss, n, su, es = self.model.state_space, self.n_samples, self.u_scale, self.e_scale
        A, B, C = balanced_realisation(ss.A, ss.B * su, ss.C / es, n)  # scaled: u = su u~, y = es y~
        b, c, d = B[:, 0], C[0], ss.D * su / es
        nx = A.shape[0]
        w = self.model.output_weights()
        cw = self.weight_error * es ** 2 / self.c_scale  # weight of the scaled output error
        rho = (self.weight_input + self.weight_change) * su ** 2 / self.c_scale
        self._sigma = self.weight_change * su ** 2 / self.c_scale
        self._wd, self._wc = cw * w * d, cw * w[:, None] * c[None, :]  # q = -(z~ wd, z~ wc) - sigma u~_j
        wdiag = sp.diags(cw * w)
        P = sp.bmat([[sp.diags(cw * w * d * d + rho), sp.kron(wdiag, sp.csc_matrix(c[None, :] * d))],
                     [None, sp.kron(wdiag, sp.csc_matrix(np.outer(c, c)))]])  # upper blocks of the Hessian
        shift = sp.diags(np.ones(n - 1), -1, shape=(n, n))
        dynamics = sp.hstack([-sp.kron(shift, sp.csc_matrix(b[:, None])),
                              sp.identity(n * nx) - sp.kron(shift, sp.csc_matrix(A))])  # x(0) = 0, x(k+1) = A x + B u
        rows, bounds = self._limit_rows(n, nx)
        cones = [clarabel.ZeroConeT(n * nx)]
        if rows:
            cones.append(clarabel.NonnegativeConeT(sum(v.size for v in bounds)))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False  # keeps the data update of q allowed
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = self.tolerance
        self._solver = clarabel.DefaultSolver(sp.triu(P, format="csc"), np.zeros(n * (1 + nx)),
                                              sp.vstack([dynamics, *rows], format="csc"),
                                              np.concatenate([np.zeros(n * nx), *bounds]), cones, settings)

    # --- per update ----------------------------------------------------------------------
    def solve(self, z: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """argmin q_e ||z - P u||^2_W + r ||u||^2 + s ||u - u_prev||^2 within the limits (exactly feasible)."""
        n, zt = self.n_samples, z / self.e_scale
        q = np.concatenate([-zt * self._wd - self._sigma * u_prev / self.u_scale, (-zt[:, None] * self._wc).ravel()])
        self._solver.update(q=q)
        start = time.perf_counter()
        sol = self._solver.solve()
        seconds = time.perf_counter() - start
        status = str(sol.status)
        u_qp = np.asarray(sol.x[:n]) * self.u_scale
        if status not in _ACCEPTED or not np.all(np.isfinite(u_qp)):
            raise LawError(f"constrained QP not solved: Clarabel status {status!r} after {sol.iterations} iterations")
        u = enforce_limits(u_qp, self.lo, self.hi, self.rate)
        self.last_solve = {"status": status, "iterations": int(sol.iterations), "seconds": seconds,
                           "correction": float(np.max(np.abs(u - u_qp)))}
        self.message = f"QP {status} in {sol.iterations} iterations ({seconds:.3g} s)"
        return u

    def _update(self, u, y):
        z = self.model.align(self.error(y)) + self.model.apply(u)  # target of P u_{j+1}
        return self.solve(z, u)
