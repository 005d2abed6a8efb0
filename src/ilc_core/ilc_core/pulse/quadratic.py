"""Quadratic stability of the vertex plant polytope: the condition under which Theorem 1 is feasible.

Theorem 1 (eq. 19-20) asks for one Lyapunov matrix P of the error system (11) at every vertex. Its first LMI
gives P - A_i P A_i^T > 0, i.e. A_i^T X A_i < X with X = P^-1; A_i = [[A_F, 0], [*, At_i]] is block lower
triangular, so the (2,2) block gives At_i^T X_22 At_i < X_22, and At_i = blkdiag(A_S,i, A_R) gives one quadratic
Lyapunov function of the vertex plants {A_S,i}. Conversely, when {A_S,i} has one, the zero filter satisfies the
LMIs (Q large along the plant's common P and the Schur A_R, Q - Z small). Hence Theorem 1 is feasible exactly
when the vertex polytope is quadratically stable, for every filter order and reference (extraction 1.4, corrected).

The common contraction rate rho_q = inf {rho : P > 0, A_i^T P A_i <= rho^2 P for all i} is found by bisection on
    max t  s.t.  tr P = 1,  P >= t I,  rho^2 P - A_i^T P A_i >= t I      (strictly feasible iff t > 0),
and rho_q >= 1 is proved by the dual certificate of the extraction: Y_i >= 0 with sum tr Y_i = 1 and
    sum_i (A_i Y_i A_i^T - Y_i) >= delta I,  delta > 0
(for any P > 0 with A_i^T P A_i <= P, sum_i <Y_i, A_i^T P A_i - P> = <P, sum_i (A_i Y_i A_i^T - Y_i)> would be
both <= 0 and >= delta tr P > 0). A mode shared by all vertices (the channel's second resonance: a common
denominator factor) has the same left eigenvectors at every vertex; in coordinates that split them off, the
vertices are block triangular with a fixed block, and a certificate with delta I > 0 can exist only on the
varying block H_i (the fixed block contracts strictly). QS of {A_i} implies QS of {H_i} (the (1,1) block of
A_i^T X A_i < X), so the dual certificate is sought on {H_i}. Both certificates are checked in numpy. The SDPs are
tiny (n_S x n_S blocks) and are passed to Clarabel directly, without cvxpy (1.2 s to import): the answer
"Theorem 1 infeasible" takes a few hundred milliseconds.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

RATE_TOL = 1e-7          # bisection stops when the bracket of rho_q is this narrow
T_FEASIBLE = 1e-9        # rho counts as feasible when max t exceeds this (tr P = 1; P's eigenvalues are ~1/n)
SHARED_TOL = 1e-9        # a left eigenvector of vertex 1 is shared when ||w^H A_i - lambda w^H|| <= this * ||A_i||
CERT_MARGIN = 1e-12      # a certificate's smallest eigenvalue must exceed this (relative to the matrices' norm)
SETTINGS = {"verbose": False, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


@dataclass(frozen=True)
class QuadraticStability:
    """The answer of quadratic_stability (rates are per sample, dimensionless)."""

    rate: float          # rho_q, the common contraction rate (upper end of the bisection bracket)
    stable: bool         # rho_q < 1, with a verified P: A_i^T P A_i < P for every vertex
    dual_margin: float   # lambda_min of sum_i (H_i Y_i H_i^T - Y_i), sum tr Y_i = 1; > 0 proves rho_q >= 1
    dual_dimension: int  # size of the blocks H_i the dual certificate is on (n without shared modes)
    seconds: float

    def describe(self) -> str:
        """One sentence for messages."""
        if self.stable:
            return f"the vertex polytope is quadratically stable (common contraction rate {self.rate:.6g} < 1)"
        relation = "> 1" if self.rate > 1.0 else "(no Lyapunov matrix verified)"
        proof = (f"; dual certificate on the {self.dual_dimension}-state varying block: sum_i (H_i Y_i H_i^T - Y_i) "
                 f">= {self.dual_margin:.3g} I with Y_i >= 0, sum tr Y_i = 1" if self.dual_margin > 0 else "")
        rate = f"common contraction rate {self.rate:.6g} {relation}"
        return f"the vertex polytope is not quadratically stable ({rate}){proof}"


@functools.cache
def _triangle(n: int):
    """Row, column and weight of Clarabel's PSD-triangle vector: upper triangle by columns, off-diagonals x sqrt 2."""
    i, j = np.triu_indices(n)
    order = np.lexsort((i, j))
    i, j = i[order], j[order]
    return i, j, np.where(i == j, 1.0, np.sqrt(2.0))


def _svec(M: np.ndarray) -> np.ndarray:
    i, j, w = _triangle(M.shape[0])
    return w * M[i, j]


def _sym_basis(n: int) -> list[np.ndarray]:
    """A basis E_k of the symmetric n x n matrices (P = sum_k p_k E_k)."""
    out = []
    for a in range(n):
        for b in range(a, n):
            E = np.zeros((n, n))
            E[a, b] = E[b, a] = 1.0
            out.append(E)
    return out


def _solve_lmis(c: np.ndarray, equalities: list, blocks: list) -> np.ndarray | None:
    """min c'x s.t. a'x = beta for (a, beta) in equalities and F_0 + sum_j x_j F_j >= 0 for each block given as
    (F_0, [F_1, ..., F_m]); x, or None when Clarabel does not solve it."""
    rows, rhs, cones = [], [], []
    if equalities:
        rows.append(np.array([a for a, _ in equalities]))
        rhs.append(np.array([beta for _, beta in equalities]))
        cones.append(clarabel.ZeroConeT(len(equalities)))
    for F0, Fs in blocks:
        rows.append(-np.column_stack([_svec(F) for F in Fs]))
        rhs.append(_svec(F0))
        cones.append(clarabel.PSDTriangleConeT(F0.shape[0]))
    A = sp.csc_matrix(np.vstack(rows))
    settings = clarabel.DefaultSettings()
    for key, value in SETTINGS.items():
        setattr(settings, key, value)
    solution = clarabel.DefaultSolver(sp.csc_matrix((c.size, c.size)), c, A, np.concatenate(rhs), cones,
                                      settings).solve()
    ok = str(solution.status) in ("Solved", "AlmostSolved")
    return np.asarray(solution.x) if ok else None


def _rate_margin(A: np.ndarray, rho: float) -> tuple[float, np.ndarray | None]:
    """(t, P) of max t s.t. tr P = 1, P >= t I, rho^2 P - A_i^T P A_i >= t I (module doc)."""
    n = A.shape[1]
    basis = _sym_basis(n)
    eye = np.eye(n)
    m = len(basis)
    trace = np.array([np.trace(E) for E in basis] + [0.0])
    blocks = [(np.zeros((n, n)), [*basis, -eye])]
    blocks += [(np.zeros((n, n)), [rho * rho * E - Ai.T @ E @ Ai for E in basis] + [-eye]) for Ai in A]
    x = _solve_lmis(np.concatenate([np.zeros(m), [-1.0]]), [(trace, 1.0)], blocks)
    if x is None:
        return -np.inf, None
    return float(x[-1]), sum(p * E for p, E in zip(x[:m], basis))


def _verified(A: np.ndarray, P: np.ndarray | None) -> bool:
    """P > 0 and P - A_i^T P A_i > 0 for every vertex, in floating point with a margin."""
    if P is None:
        return False
    P = (P + P.T) / 2
    mats = [P] + [P - Ai.T @ P @ Ai for Ai in A]
    return all(np.linalg.eigvalsh((M + M.T) / 2)[0] > CERT_MARGIN * max(1.0, np.linalg.norm(M, 2)) for M in mats)


def varying_part(A: np.ndarray) -> np.ndarray:
    """The blocks H_i = K^T A_i K on the complement of the left eigenvectors shared by every vertex (module doc);
    A itself when there are none."""
    lam, left = sla.eig(A[0], left=True, right=False)
    shared = [left[:, k] for k in range(lam.size)
              if all(np.linalg.norm(left[:, k].conj() @ Ai - lam[k] * left[:, k].conj())
                     <= SHARED_TOL * np.linalg.norm(Ai, 2) for Ai in A)]
    if not shared or len(shared) == lam.size:
        return A
    N = sla.orth(np.column_stack([np.real(w) for w in shared] + [np.imag(w) for w in shared]))
    K = sla.null_space(N.T)
    return np.einsum("ji,vjk,kl->vil", K, A, K)


def dual_certificate(A: np.ndarray) -> float:
    """max delta s.t. Y_i >= 0, sum tr Y_i = 1, sum_i (A_i Y_i A_i^T - Y_i) >= delta I, re-checked in numpy
    (Y_i projected on the PSD cone and renormalised): the returned delta > 0 proves that no P > 0 has
    A_i^T P A_i <= P for all i; <= 0 proves nothing."""
    V, n = A.shape[0], A.shape[1]
    basis = _sym_basis(n)
    m = len(basis)
    count = V * m + 1  # Y_1..Y_V, delta
    trace = np.zeros(count)
    for v in range(V):
        trace[v * m:(v + 1) * m] = [np.trace(E) for E in basis]
    zero = [np.zeros((n, n))] * count
    blocks = []
    for v in range(V):
        Fs = list(zero)
        Fs[v * m:(v + 1) * m] = basis
        blocks.append((np.zeros((n, n)), Fs))
    Fs = [A[v] @ E @ A[v].T - E for v in range(V) for E in basis] + [-np.eye(n)]
    blocks.append((np.zeros((n, n)), Fs))
    c = np.zeros(count)
    c[-1] = -1.0
    x = _solve_lmis(c, [(trace, 1.0)], blocks)
    if x is None:
        return -np.inf
    Ys = []
    for v in range(V):
        Y = sum(p * E for p, E in zip(x[v * m:(v + 1) * m], basis))
        w, U = np.linalg.eigh((Y + Y.T) / 2)
        Ys.append((U * np.clip(w, 0.0, None)) @ U.T)
    total = sum(np.trace(Y) for Y in Ys)
    if total <= 0:
        return -np.inf
    S = sum(A[v] @ Ys[v] @ A[v].T - Ys[v] for v in range(V)) / total
    return float(np.linalg.eigvalsh((S + S.T) / 2)[0])


def quadratic_stability(A) -> QuadraticStability:
    """Common contraction rate of the matrices A (V, n, n) and, when it is not below 1, the dual certificate.

    The bracket starts at [max spectral radius, max spectral norm] (below the first no P exists, at the second
    P = I works) and is halved until it is RATE_TOL wide; ``stable`` needs the last feasible P to pass
    _verified."""
    t0 = time.perf_counter()
    A = np.asarray(A, dtype=float)
    lo = float(np.max(np.abs(np.linalg.eigvals(A))))
    hi = float(max(np.linalg.norm(Ai, 2) for Ai in A)) * (1 + 1e-9)
    best = np.eye(A.shape[1])  # valid at the initial hi
    while hi - lo > RATE_TOL:
        mid = (lo + hi) / 2
        t, P = _rate_margin(A, mid)
        if t > T_FEASIBLE:
            hi, best = mid, P
        else:
            lo = mid
    stable = hi < 1.0 and _verified(A, best)
    H = varying_part(A)
    margin = np.nan if stable else dual_certificate(H)
    return QuadraticStability(hi, stable, margin, H.shape[1], time.perf_counter() - t0)
