"""Theorem 2 of Khalate et al.: robust design with parameter-dependent Lyapunov matrices.

Corrected form of eq. (21)-(24) (extraction 2.6). Variables: W, one P_i = [[P1_i, P3_i^T], [P3_i, P2_i]]
per vertex, a constant structured slack L = [[L11, L12, L13], [L11, L22, L13], [L31, L32, L33]] and an
unstructured Z = [[Z11, Z12], [Z21, Z22]]. Per vertex i (At_i = A_tilde(Delta_i), not A(Delta_i)):
    S4_i = -[[Z11^T, Z21^T Bt_S,i^T + L12 At_i^T + L13 Bt_R^T], [Z11^T, Z21^T Bt_S,i^T + L22 At_i^T + L13 Bt_R^T]]
    S5   = [[L11 + L11^T, L11^T + L12], [L11 + L12^T, L22 + L22^T]]
    S6_i = -[Z12^T, Z22 Bt_S,i^T + L32 At_i^T + L33 Bt_R^T],   S7 = [L31 + L13^T, L32 + L13^T]
    S8_i = [Ct P3_i, Ct P2_i]^T
    [[P_i, S4_i^T, S6_i^T], [S4_i, S5 - P_i, S7^T], [S6_i, S7, 2 L33 - 1]] > 0      (21)
    [[W, S8_i^T], [S8_i, P_i]] > 0,   min trace W                                     (22)
(22) is imposed in its equivalent linear form W > C P_i C^T (see _conic_data).
Filter: [[A_F, B_F], [C_F, D_F]] = Z M^-1, M = [[L11^T, L31^T], [L13^T, L33]]  (24 corrected; the printed
M^-1 Z gives an unstable filter).

The LMIs are assembled in SCS's conic layout directly (no cvxpy compilation; sdp.solve_conic) from the
entries of their terms X, X^T and X R (constant R); strict > 0 is >= sdp.EPS I. lmi_matrices evaluates
(21) in numpy at a point (the strict check, lmi_margin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ilc_core.pulse.sdp import EPS, FilterSolution, lmi_constants, matrix_margin, solve_conic, svec_position


@dataclass(frozen=True)
class Layout:
    """Index arrays of the variables in x (one per entry; a symmetric P_i shares the index of (p, q) and (q, p))."""

    W: int
    P: list           # (2n, 2n) each
    L11: np.ndarray   # (n, n)
    L12: np.ndarray
    L22: np.ndarray
    L13: np.ndarray   # (n, 1)
    L31: np.ndarray   # (1, n)
    L32: np.ndarray   # (1, n)
    L33: np.ndarray   # (1, 1)
    Z11: np.ndarray   # (n, n)
    Z12: np.ndarray   # (n, 1)
    Z21: np.ndarray   # (1, n)
    Z22: np.ndarray   # (1, 1)
    size: int

    @classmethod
    def of(cls, n: int, vertices: int) -> Layout:
        count = [1]  # x[0] = W

        def block(rows: int, cols: int) -> np.ndarray:
            start = count[0]
            count[0] += rows * cols
            return np.arange(start, count[0]).reshape(rows, cols)

        P = []
        lo_i, lo_j = np.tril_indices(2 * n)
        for _ in range(vertices):
            idx = np.empty((2 * n, 2 * n), dtype=int)
            idx[lo_i, lo_j] = idx[lo_j, lo_i] = count[0] + np.arange(lo_i.size)
            count[0] += lo_i.size
            P.append(idx)
        parts = dict(L11=block(n, n), L12=block(n, n), L22=block(n, n), L13=block(n, 1), L31=block(1, n),
                     L32=block(1, n), L33=block(1, 1), Z11=block(n, n), Z12=block(n, 1), Z21=block(1, n),
                     Z22=block(1, 1))
        return cls(W=0, P=P, size=count[0], **parts)

    def values(self, x: np.ndarray) -> dict:
        """The variables' values at x, by name (P: a list)."""
        out = {name: x[getattr(self, name)] for name in ("L11", "L12", "L22", "L13", "L31", "L32", "L33", "Z11",
                                                          "Z12", "Z21", "Z22")}
        return {**out, "W": float(x[self.W]), "P": [x[idx] for idx in self.P]}


class _Entries:
    """(row, col, variable, coefficient) entries of one matrix that is affine in x."""

    def __init__(self):
        self.parts = []

    def add(self, row0: int, col0: int, idx: np.ndarray, right: np.ndarray | None = None, sign: float = 1.0):
        """sign * X R placed with its top-left at (row0, col0); X given by its index array (X^T: idx.T)."""
        a, b = idx.shape
        R = np.eye(b) if right is None else np.asarray(right, dtype=float)
        u, v, j = np.meshgrid(np.arange(a), np.arange(b), np.arange(R.shape[1]), indexing="ij")
        coef = sign * R[v, j]                      # (X R)[u, j] = sum_v X[u, v] R[v, j]
        keep = coef != 0
        self.parts.append((row0 + u[keep], col0 + j[keep], idx[u[keep], v[keep]], coef[keep]))

    def arrays(self):
        return tuple(np.concatenate(p) for p in zip(*self.parts))


def _conic_data(vertices: list, lay: Layout):
    """min W s.t. W - Ct P2_i Ct^T >= 0 (V rows) and sym(M_i(x)) - EPS I in S^(4n+1)_+ (eq. 21) as s = b - A x."""
    n = vertices[0][0].shape[0]
    N, V = 4 * n + 1, len(vertices)
    rows, cols, vals = [], [], []
    Ct = vertices[0][3].reshape(1, -1)
    for v, (At, Bs, Br, _) in enumerate(vertices):
        Bs, Br = Bs.reshape(1, -1), Br.reshape(1, -1)      # Bt_S,i^T and Bt_R^T
        m = _Entries()
        m.add(0, 0, lay.P[v])                              # P_i
        for r0, L in ((2 * n, lay.L12), (3 * n, lay.L22)):  # S4_i (block 21), its transpose is block 12
            m.add(r0, 0, lay.Z11.T, sign=-1.0)
            m.add(r0, n, lay.Z21.T, Bs, -1.0)
            m.add(r0, n, L, At.T, -1.0)
            m.add(r0, n, lay.L13, Br, -1.0)
        m.add(4 * n, 0, lay.Z12.T, sign=-1.0)              # S6_i (block 31)
        m.add(4 * n, n, lay.Z22, Bs, -1.0)
        m.add(4 * n, n, lay.L32, At.T, -1.0)
        m.add(4 * n, n, lay.L33, Br, -1.0)
        for c0, L in ((2 * n, lay.L31), (3 * n, lay.L32)):  # S7 (block 32)
            m.add(4 * n, c0, L)
            m.add(4 * n, c0, lay.L13.T)
        for (r0, c0), terms in {(2 * n, 2 * n): (lay.L11, lay.L11.T), (2 * n, 3 * n): (lay.L11.T, lay.L12),
                                (3 * n, 2 * n): (lay.L11, lay.L12.T), (3 * n, 3 * n): (lay.L22, lay.L22.T)}.items():
            for idx in terms:                              # S5
                m.add(r0, c0, idx)
        m.add(2 * n, 2 * n, lay.P[v], sign=-1.0)           # S5 - P_i
        m.add(4 * n, 4 * n, lay.L33, sign=2.0)             # 2 L33 (- 1: in b)
        r, c, var, coef = m.arrays()
        # sym(M)[a, b] = (M[a, b] + M[b, a]) / 2, a >= b: the diagonal blocks are listed whole (half of each
        # off-diagonal entry each way), the blocks below them only (their transposes above add the other half)
        lo, hi = 2 * n, 4 * n
        in_diagonal_block = ((r < lo) & (c < lo)) | ((r >= lo) & (r < hi) & (c >= lo) & (c < hi))
        weight = np.where(in_diagonal_block & (r != c), 0.5, 1.0)
        pos, scale = svec_position(np.maximum(r, c), np.minimum(r, c), N)
        rows.append(V + v * N * (N + 1) // 2 + pos)
        cols.append(var)
        vals.append(-scale * weight * coef)               # s = b - A x
        p2 = lay.P[v][n:, n:]
        rows.append(np.full(1 + n * n, v))
        cols.append(np.concatenate([[lay.W], p2.ravel()]))
        vals.append(np.concatenate([[-1.0], np.outer(Ct, Ct).ravel()]))  # s = W - Ct P2_i Ct^T
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    A = sp.csr_matrix((vals, (rows, cols)), shape=(V + V * N * (N + 1) // 2, lay.size))  # duplicates summed
    b = lmi_constants(V, N, EPS)                           # -EPS I, the -1 of 2 L33 - 1
    c = np.zeros(lay.size)
    c[lay.W] = 1.0
    return A, b, c


def lmi_matrices(vertices: list, val: dict) -> list[np.ndarray]:
    """The matrices of (21) at the variables' values ``val`` (Layout.values), in numpy."""
    S5 = np.block([[val["L11"] + val["L11"].T, val["L11"].T + val["L12"]],
                   [val["L11"] + val["L12"].T, val["L22"] + val["L22"].T]])
    S7 = np.hstack([val["L31"] + val["L13"].T, val["L32"] + val["L13"].T])
    out = []
    for (At, Bs, Br, _), P in zip(vertices, val["P"]):
        Bs, Br = Bs.reshape(1, -1), Br.reshape(1, -1)
        S4 = -np.block([[val["Z11"].T, val["Z21"].T @ Bs + val["L12"] @ At.T + val["L13"] @ Br],
                        [val["Z11"].T, val["Z21"].T @ Bs + val["L22"] @ At.T + val["L13"] @ Br]])
        S6 = -np.hstack([val["Z12"].T, val["Z22"] @ Bs + val["L32"] @ At.T + val["L33"] @ Br])
        M = np.block([[P, S4.T, S6.T], [S4, S5 - P, S7.T], [S6, S7, 2 * val["L33"] - 1.0]])
        out.append((M + M.T) / 2)
    return out


def recover(Z: np.ndarray, L11: np.ndarray, L13: np.ndarray, L31: np.ndarray, L33: float):
    """Theta_F = Z M^-1 (eq. 24 corrected); returns (A_F, B_F, C_F, D_F, cond(M))."""
    n = L11.shape[0]
    M = np.block([[L11.T, L31.reshape(-1, 1)], [L13.reshape(1, -1), np.array([[L33]])]])
    theta = np.linalg.solve(M.T, Z.T).T
    return theta[:n, :n], theta[:n, n], theta[n, :n], float(theta[n, n]), float(np.linalg.cond(M))


def analysis_point(P: list, L11, L12, L22, L13, L31, L32, L33: float):
    """The synthesis point as a point of the fixed-filter analysis LMI (analysis.py, eq. 27) of the recovered filter:
    (21) is (27) with the structured slack La = [[L11, L12], [L11, L22]], Lb = [L13; L13], Lc = [L31, L32],
    Ld = L33 once Z = Theta_F M (28) is substituted back; returns (P_i list, La, Lb, Lc, Ld)."""
    La = np.block([[L11, L12], [L11, L22]])
    Lb = np.concatenate([L13.ravel(), L13.ravel()])
    Lc = np.concatenate([L31.ravel(), L32.ravel()])
    return [(Pi + Pi.T) / 2 for Pi in P], La, Lb, Lc, float(L33)


def parameter_dependent(vertices: list) -> FilterSolution:
    """Solve the corrected eq. (21)-(23) for the augmented vertex plants [(At_i, Bt_S,i, Bt_R, Ct)]."""
    n = vertices[0][0].shape[0]
    layout = Layout.of(n, len(vertices))
    A, b, c = _conic_data(vertices, layout)
    x, status, solver, seconds = solve_conic(A, b, c, len(vertices), [4 * n + 1] * len(vertices), "Theorem 2")
    val = layout.values(x)
    Z = np.block([[val["Z11"], val["Z12"]], [val["Z21"], val["Z22"]]])
    L33 = float(val["L33"].item())
    A_F, B_F, C_F, D_F, cond = recover(Z, val["L11"], val["L13"], val["L31"], L33)
    raw = {"Z": Z, "L11": val["L11"], "L13": val["L13"], "L31": val["L31"], "L33": L33,
           "analysis_point": analysis_point(val["P"], val["L11"], val["L12"], val["L22"], val["L13"], val["L31"],
                                            val["L32"], L33)}
    Ct = vertices[0][3].reshape(1, -1)
    gamma = max([val["W"]] + [float((Ct @ P[n:, n:] @ Ct.T).item()) for P in val["P"]])  # (22)
    margin = min(matrix_margin(M) for M in lmi_matrices(vertices, val))
    return FilterSolution(A_F, B_F, C_F, D_F, gamma, status, seconds, solver, cond, margin, raw)
