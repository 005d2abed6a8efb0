"""Primal-dual interior-point method for the LMI problems of this package (Schur-complement form).

Problem (SCS's conic layout, as cvxpy's ``get_problem_data(cp.SCS)`` gives it; no equality rows):
    min c'x   s.t.   s = b - A x  in  K = R^l_+ x S^n1_+ x ... (PSD blocks as svec: lower triangle by
                     columns, off-diagonals scaled by sqrt 2),
    dual:  max -b'z  s.t.  A'z + c = 0,  z in K.
Infeasible-start Mehrotra predictor-corrector with the Nesterov-Todd direction (Todd, Toh and Tutuncu,
SIAM J. Optim. 8 (1998); the SDPT3 scheme). Each iteration eliminates the cone variables and solves the
Schur system M dx = r, M = sum_k A_k' (W_k (x) W_k) A_k (W_k the NT scaling of block k), by block
elimination of the variables private to one block (_SchurSystem) and iterative refinement.
Why not Clarabel alone: its sparse KKT factorisation fills in completely when variables shared by all
LMIs (Theorem 2's slack and filter variables) couple the PSD blocks (2.3 s per iteration at n = 12),
whereas M is only m x m (m = 1839 there) with four 300 x 300 private blocks; ~0.3 s per iteration.
BLAS runs single-threaded inside solve() (threadpoolctl; process-wide while it runs).

The method reports ``converged`` only at a small duality gap with small residuals; callers (sdp.solve)
fall back to Clarabel otherwise, and every result is checked against its own LMIs afterwards.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.linalg.blas as blas
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

TOL_GAP = 2e-4           # duality gap relative to the objective, |p - d| / max(|p|, |d|): the bound is within
                         # 0.02 % of the optimum (the paper's LMI Lab ran at ~1e-2)
TOL_FEAS = 1e-6          # relative primal and dual residuals
MAX_ITER = 50
START = 3.0              # X0 = Z0 = START * I for the scaled design problems
# The PSD blocks' Schur matrices are formed in two threads (a pool per solve) with single-threaded BLAS:
# on 2 cores this is faster than one thread with two BLAS threads (the products are memory-bound batches).
THREADS = 2
REGULARISATION = 1e-13   # diagonal of each factored block scaled by 1 + this (refinement undoes it); relative to
                         # each entry, not to the largest one: the variables' scales differ by decades
REFINE_STEPS = 8         # iterative refinement of the Schur solve: at most this many steps,
REFINE_GAIN = 2.0        # and only while each one reduces the residual by this factor


@dataclass
class IPMResult:
    x: np.ndarray        # primal variables
    s: np.ndarray        # slack b - A x (in K)
    z: np.ndarray        # dual variables (in K)
    status: str          # "optimal" (gap < TOL_GAP, residuals < TOL_FEAS) or "failed: ..."
    iterations: int
    gap: float           # final duality gap relative to the objective
    seconds: float

    @property
    def converged(self) -> bool:
        return not self.status.startswith("failed")


class _PSDBlock:
    """One PSD cone: its rows of A, the svec <-> matrix maps and the variables it involves."""

    def __init__(self, n: int, rows: np.ndarray, A: sp.csr_matrix):
        self.n, self.rows = n, rows
        self.i, self.j = np.array([(i, j) for j in range(n) for i in range(j, n)]).T  # SCS svec order
        self.w = np.where(self.i == self.j, 1.0, np.sqrt(2.0))
        self.A_k = A[rows, :].tocsc()
        self.cols = np.flatnonzero(np.diff(self.A_k.indptr))   # the variables it involves

    def use_columns(self, cols: np.ndarray) -> None:
        """Fix the order of the involved variables for schur() and build its operands."""
        n, m_k = self.n, cols.size
        self.cols = cols
        coo = self.A_k[:, cols].tocoo()
        a, b, x = self.i[coo.row], self.j[coo.row], coo.data / self.w[coo.row]
        off = a != b                              # entries of B_j = mat(column j of A_k), both triangles
        r, c, j, x = (np.concatenate([a, b[off]]), np.concatenate([b, a[off]]),
                      np.concatenate([coo.col, coo.col[off]]), np.concatenate([x, x[off]]))
        # the non-zero rows of the B_j: pair t = (row r, variable j) with R[t] = B_j[r, :] (B_j's are very sparse)
        pairs, t = np.unique(j * n + r, return_inverse=True)
        self._pair_j, self._pair_r = np.divmod(pairs, n)
        self.R = sp.csr_matrix((x, (t, c)), shape=(pairs.size, n))
        self.B_flat = sp.csr_matrix((x, (j, r * n + c)), shape=(m_k, n * n))   # row j: B_j flattened
        self._Yt, self._Ct = np.zeros((n, n, m_k)), np.empty((n, n * m_k))     # Yt stays 0 off the pairs

    def mat(self, v: np.ndarray) -> np.ndarray:
        M = np.empty((self.n, self.n))
        M[self.i, self.j] = M[self.j, self.i] = v / self.w
        return M

    def vec(self, M: np.ndarray) -> np.ndarray:
        return (M[self.i, self.j] + M[self.j, self.i]) * (self.w / 2)

    def schur(self, W: np.ndarray) -> np.ndarray:
        """The block's Schur matrix [<B_i, W B_j W>] over its variables (self.cols). Yt[r, b, j] = (B_j W)[r, b]
        from the non-zero rows of the B_j only (R W, scattered into the fixed buffer), then one GEMM
        Ct[a, (b, j)] = (W B_j W)[a, b]."""
        self._Yt[self._pair_r, :, self._pair_j] = self.R @ W
        np.matmul(W, self._Yt.reshape(self.n, -1), out=self._Ct)
        return self.B_flat @ self._Ct.reshape(self.n * self.n, -1)


class _SchurSystem:
    """M = sum_k M_k + M_lp in arrow form: variables private to one PSD block (Theorem 2's P_i) form
    diagonal blocks D_k, the rest (shared) the corner E, coupled by B_k. Factorisation D_k = L_k L_k',
    E - sum_k B_k' D_k^-1 B_k = L_S L_S' (the dense Cholesky of M when nothing is private)."""

    def __init__(self, blocks: list, A_lp: sp.csc_matrix, m: int, pool: ThreadPoolExecutor | None = None):
        self._map = pool.map if pool is not None else map
        owner = np.full(m, -1)                 # PSD block of a private variable, -1: shared
        count = np.zeros(m, dtype=int)
        for k, blk in enumerate(blocks):
            owner[blk.cols] = k
            count[blk.cols] += 1
        owner[count != 1] = -1
        u, v, r, coef = _lp_pairs(A_lp)
        cross = (owner[u] >= 0) & (owner[v] >= 0) & (owner[u] != owner[v])
        owner[u[cross]] = owner[v[cross]] = -1    # an LP row may not couple private variables of two blocks
        self.private = [np.flatnonzero(owner == k) for k in range(len(blocks))]
        shared = np.flatnonzero(owner == -1)
        self.shared = shared[np.argsort(-count[shared], kind="stable")]  # common to most blocks first
        local = np.empty(m, dtype=int)
        for idx in [*self.private, self.shared]:
            local[idx] = np.arange(idx.size)
        self.shared_pos = []                   # per block: positions in E of its shared variables
        for k, blk in enumerate(blocks):
            shared_k = self.shared[np.isin(self.shared, blk.cols[owner[blk.cols] == -1])]
            blk.use_columns(np.concatenate([self.private[k], shared_k]))
            pos = local[shared_k]
            contiguous = pos.size > 0 and pos[-1] - pos[0] + 1 == pos.size
            self.shared_pos.append(slice(pos[0], pos[-1] + 1) if contiguous else pos)
        self.blocks = blocks
        ns = self.shared.size
        self.E = np.zeros((ns, ns))
        self.D = [np.zeros((p.size, p.size)) for p in self.private]
        self.B = [np.zeros((p.size, ns)) for p in self.private]
        # LP part M_lp[u, v] = sum_r A[r, u] w_r A[r, v], scattered into E, D_k and B_k (upper-right only)
        gu, gv = owner[u], owner[v]
        self.lp_targets = []
        for target, mask, stride in [(self.E, (gu == -1) & (gv == -1), ns)] + \
                [(self.D[k], (gu == k) & (gv == k), self.D[k].shape[1]) for k in range(len(blocks))] + \
                [(self.B[k], (gu == k) & (gv == -1), ns) for k in range(len(blocks))]:
            if mask.any():
                self.lp_targets.append((target, local[u[mask]] * stride + local[v[mask]], r[mask], coef[mask]))

    def assemble(self, Ws: list, lp_weights: np.ndarray, regularisation: float) -> None:
        for part in [self.E, *self.D, *self.B]:
            part.fill(0.0)
        schur = list(self._map(lambda bw: bw[0].schur(bw[1]), zip(self.blocks, Ws)))
        for Mk, pos, D, B in zip(schur, self.shared_pos, self.D, self.B):
            p = D.shape[0]
            D += Mk[:p, :p]
            B[:, pos] += Mk[:p, p:]
            self.E[(pos, pos) if isinstance(pos, slice) else np.ix_(pos, pos)] += Mk[p:, p:]
        for target, flat, r, coef in self.lp_targets:
            np.add.at(target.reshape(-1), flat, coef * lp_weights[r])

        def eliminate(DB):
            D, B = DB
            L = sla.cholesky(D + np.diag(regularisation * np.diag(D)), lower=True, check_finite=False)
            F = sla.solve_triangular(L, B, lower=True, check_finite=False)
            FtF = blas.dsyrk(1.0, F, trans=1, lower=1) if F.size else np.zeros((F.shape[1],) * 2)
            return L, F, FtF  # F' F: its lower triangle, all that the Cholesky of S reads

        parts = list(self._map(eliminate, zip(self.D, self.B)))
        self.L, self.F = [p[0] for p in parts], [p[1] for p in parts]
        S = self.E - sum((p[2] for p in parts), np.zeros_like(self.E))
        S[np.diag_indices_from(S)] *= 1.0 + regularisation
        self.L_S = sla.cholesky(S, lower=True, check_finite=False)

    def matvec(self, x: np.ndarray) -> np.ndarray:
        y = np.empty_like(x)
        xs = x[self.shared]
        ys = self.E @ xs
        for p, D, B in zip(self.private, self.D, self.B):
            y[p] = D @ x[p] + B @ xs
            ys += B.T @ x[p]
        y[self.shared] = ys
        return y

    def _solve_factor(self, r: np.ndarray) -> np.ndarray:
        x = np.empty_like(r)
        t = [sla.solve_triangular(L, r[p], lower=True, check_finite=False) for L, p in zip(self.L, self.private)]
        rs = r[self.shared] - sum((F.T @ tk for F, tk in zip(self.F, t)), np.zeros(self.shared.size))
        xs = sla.cho_solve((self.L_S, True), rs, check_finite=False)
        x[self.shared] = xs
        for L, F, tk, p in zip(self.L, self.F, t, self.private):
            x[p] = sla.solve_triangular(L, tk - F @ xs, lower=True, trans="T", check_finite=False)
        return x

    def solve(self, r: np.ndarray) -> np.ndarray:
        """M^-1 r: the regularised factor, then iterative refinement against M itself while it gains at least
        a factor REFINE_GAIN per step (at most REFINE_STEPS; near the optimum M reaches condition ~1e14, and two
        fixed steps left errors that accumulated in the dual residual until the method stalled)."""
        x = self._solve_factor(r)
        res = r - self.matvec(x)
        norm, floor = np.linalg.norm(res), 1e-15 * np.linalg.norm(r)
        for _ in range(REFINE_STEPS):
            if norm <= floor:
                break
            trial = x + self._solve_factor(res)
            res_trial = r - self.matvec(trial)
            norm_trial = np.linalg.norm(res_trial)
            if norm_trial < norm:
                x, res = trial, res_trial
            if norm_trial > norm / REFINE_GAIN:
                break
            norm = norm_trial
        return x


def _lp_pairs(A_lp: sp.csc_matrix):
    """All (u, v, r, A[r, u] A[r, v]) over the LP rows r: the pattern of A_lp' diag(w) A_lp."""
    rows = A_lp.tocsr()
    u, v, r, coef = [np.zeros(0, dtype=int)], [np.zeros(0, dtype=int)], [np.zeros(0, dtype=int)], [np.zeros(0)]
    for k in range(rows.shape[0]):
        idx, val = rows.indices[rows.indptr[k]:rows.indptr[k + 1]], rows.data[rows.indptr[k]:rows.indptr[k + 1]]
        u.append(np.repeat(idx, idx.size))
        v.append(np.tile(idx, idx.size))
        r.append(np.full(idx.size ** 2, k))
        coef.append(np.outer(val, val).ravel())
    return tuple(np.concatenate(part) for part in (u, v, r, coef))


def _nt_scaling(X: np.ndarray, Z: np.ndarray):
    """G with W = G G', W Z W = X, and d with G' Z G = G^-1 X G^-T = diag(d); also G^-1."""
    Lx, Lz = np.linalg.cholesky(X), np.linalg.cholesky(Z)
    U, d, Vt = sla.svd(Lz.T @ Lx, check_finite=False)
    G = (Lx @ Vt.T) / np.sqrt(d)
    G_inv = (U.T / np.sqrt(d)[:, None]) @ Lz.T
    return G, G_inv, d


def _max_step_psd(X: np.ndarray, dX: np.ndarray) -> float:
    L = np.linalg.cholesky(X)
    Li = sla.solve_triangular(L, np.eye(L.shape[0]), lower=True, check_finite=False)
    lam = np.linalg.eigvalsh(Li @ dX @ Li.T)[0]
    return np.inf if lam >= 0 else -1.0 / lam


def _max_step_lp(x: np.ndarray, dx: np.ndarray) -> float:
    neg = dx < 0
    return float(np.min(-x[neg] / dx[neg])) if neg.any() else np.inf


def _lyapunov(d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """H with (D H + H D) / 2 = R for D = diag(d)."""
    return 2 * R / (d[:, None] + d[None, :])


def solve(A, b: np.ndarray, c: np.ndarray, nonneg: int, psd: list[int]) -> IPMResult:
    """Solve the problem; never raises for numerical trouble (the status says "failed: ...")."""
    with threadpool_limits(1, user_api="blas"), ThreadPoolExecutor(THREADS) as pool:
        return _solve(sp.csr_matrix(A), b, c, nonneg, psd, pool)


def _solve(A, b, c, nonneg, psd, pool) -> IPMResult:
    t0 = time.perf_counter()
    AT = A.T.tocsr()
    m = A.shape[1]
    lp = np.arange(nonneg)
    A_lp = A[lp, :].tocsc()
    blocks, row = [], nonneg
    for n in psd:
        blocks.append(_PSDBlock(n, np.arange(row, row + n * (n + 1) // 2), A))
        row += n * (n + 1) // 2
    if row != A.shape[0]:
        raise ValueError(f"cone sizes cover {row} rows, A has {A.shape[0]}")
    degree = nonneg + sum(psd)
    system = _SchurSystem(blocks, A_lp, m, pool)
    x = np.zeros(m)
    s, z = np.empty(row), np.empty(row)
    s[lp] = z[lp] = START
    for blk in blocks:
        s[blk.rows] = z[blk.rows] = blk.vec(START * np.eye(blk.n))
    norm_b, norm_c = np.linalg.norm(b), np.linalg.norm(c)
    best, stalled = np.inf, 0
    for it in range(MAX_ITER + 1):
        r_dual = -c - AT @ z            # A'z + c = 0
        r_primal = b - s - A @ x        # s = b - A x
        mu = float(z @ s) / degree
        p_obj, d_obj = float(c @ x), float(-b @ z)
        gap = abs(p_obj - d_obj) / max(abs(p_obj), abs(d_obj), 1e-9)
        infeas = max(np.linalg.norm(r_primal) / (1 + norm_b), np.linalg.norm(r_dual) / (1 + norm_c))
        if gap < TOL_GAP and infeas < TOL_FEAS:
            status = "optimal"
            break
        progress = max(abs(p_obj - d_obj) / (1 + abs(p_obj) + abs(d_obj)), infeas)  # SDPT3's measure
        stalled = stalled + 1 if progress > 0.9 * best else 0
        best = min(best, progress)
        if stalled >= 3 or it == MAX_ITER:
            why = "stalled" if stalled >= 3 else "iteration limit"
            status = f"failed: {why} at gap {gap:.1e}, residual {infeas:.1e}"
            break
        try:
            step = _iteration(A, AT, lp, blocks, system, x, s, z, r_primal, r_dual, mu, degree)
        except np.linalg.LinAlgError as exc:
            status = f"failed: {exc} at iteration {it}"
            break
        x, s, z = step
    return IPMResult(x, s, z, status, it, gap, time.perf_counter() - t0)


def _iteration(A, AT, lp, blocks, system, x, s, z, r_primal, r_dual, mu, degree):
    """One predictor-corrector step; returns the new (x, s, z)."""
    Zs = [blk.mat(s[blk.rows]) for blk in blocks]
    Xs = [blk.mat(z[blk.rows]) for blk in blocks]
    scaling = [_nt_scaling(X, Z) for X, Z in zip(Xs, Zs)]
    Ws = [G @ G.T for G, _, _ in scaling]
    system.assemble(Ws, z[lp] / s[lp], REGULARISATION)

    def direction(rc_lp, H):
        """Solve dZ = r_primal - A dx (as ds), dX + W dZ W = G H G' (per block), A'dX = r_dual."""
        R = [G @ Hk @ G.T for (G, _, _), Hk in zip(scaling, H)]
        v = np.empty_like(s)
        v[lp] = (rc_lp - z[lp] * r_primal[lp]) / s[lp]
        for blk, W, Rk in zip(blocks, Ws, R):
            v[blk.rows] = blk.vec(Rk - W @ blk.mat(r_primal[blk.rows]) @ W)
        dx = system.solve(r_dual - AT @ v)
        ds = r_primal - A @ dx
        dz = np.empty_like(z)
        dz[lp] = (rc_lp - z[lp] * ds[lp]) / s[lp]
        for blk, W, Rk in zip(blocks, Ws, R):
            dz[blk.rows] = blk.vec(Rk - W @ blk.mat(ds[blk.rows]) @ W)
        return dx, ds, dz

    def step_lengths(ds, dz):
        a_z, a_s = _max_step_lp(z[lp], dz[lp]), _max_step_lp(s[lp], ds[lp])
        for blk, X, Z in zip(blocks, Xs, Zs):
            a_z = min(a_z, _max_step_psd(X, blk.mat(dz[blk.rows])))
            a_s = min(a_s, _max_step_psd(Z, blk.mat(ds[blk.rows])))
        return a_z, a_s

    # predictor (affine scaling): in NT-scaled coordinates dX~ + dZ~ = -D
    H = [_lyapunov(d, -np.diag(d ** 2)) for _, _, d in scaling]
    dx, ds, dz = direction(-z[lp] * s[lp], H)
    a_z, a_s = (min(1.0, a) for a in step_lengths(ds, dz))
    mu_aff = float((z + a_z * dz) @ (s + a_s * ds)) / degree
    sigma = min(1.0, (mu_aff / mu) ** max(1.0, 3 * min(a_z, a_s) ** 2))
    # corrector: centring sigma*mu and Mehrotra's second-order term
    H = []
    for blk, (G, G_inv, d) in zip(blocks, scaling):
        P = (G_inv @ blk.mat(dz[blk.rows]) @ G_inv.T) @ (G.T @ blk.mat(ds[blk.rows]) @ G)
        H.append(_lyapunov(d, sigma * mu * np.eye(blk.n) - np.diag(d ** 2) - (P + P.T) / 2))
    dx, ds, dz = direction(sigma * mu - z[lp] * s[lp] - dz[lp] * ds[lp], H)
    a_z, a_s = step_lengths(ds, dz)
    tau = 0.9 + 0.09 * min(a_z, a_s, 1.0)
    a_z, a_s = min(1.0, tau * a_z), min(1.0, tau * a_s)
    return x + a_s * dx, s + a_s * ds, z + a_z * dz
