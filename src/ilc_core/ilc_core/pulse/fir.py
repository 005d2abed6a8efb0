"""FIR pulse with voltage bounds: the constrained alternative to the rational filters.

F(q, beta) = sum_j beta_j q^-j, u(k) = beta_k for k < N (extraction 2.2 item 1, 2.9). For one model the
infinite-horizon cost is an exact convex quadratic, J(beta) = beta^T R beta - 2 c^T beta + ||H_ref||^2
with R_jl = r(|j - l|), r(t) = C_S A_S^t P C_S^T (P = A_S P A_S^T + B_S B_S^T) and
c_j = C_R A_R^j X C_S^T (X = A_R X A_S^T + B_R B_S^T). The design minimises the worst case over a set
of models subject to |beta_j| <= V (an SOCP), and grows that set by exchange: the worst point of the
dense verification grid is added until the design set's worst case is within ``rtol`` of the grid's.
The common-Lyapunov LMI of extraction 2.9 has dimension 2 (n_S + N - 1 + n_R) + 1 (119 for N = 48),
beyond what an interior-point solver handles in reasonable time here, so no LMI certificate is
computed for FIR pulses: their gamma_upper is the dense-grid worst case (see design.py).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from ilc_core.pulse.sdp import solve


def quadratic_cost(A_S, B_S, C_S, A_R, B_R, C_R, length: int):
    """(R, c) of J(beta) = beta^T R beta - 2 c^T beta + ||H_ref||^2 for one plant (exact, module doc)."""
    P = solve_discrete_lyapunov(A_S, np.outer(B_S, B_S))
    X = _sylvester(A_R, A_S, np.outer(B_R, B_S))
    r, c = np.empty(length), np.empty(length)
    v, w = P @ C_S, X @ C_S  # A_S^t P C_S^T and A_R^j X C_S^T
    for t in range(length):
        r[t], c[t] = C_S @ v, C_R @ w
        v, w = A_S @ v, A_R @ w
    idx = np.abs(np.arange(length)[:, None] - np.arange(length)[None, :])
    return r[idx], c


def _sylvester(A1, A2, Q):
    """X = A1 X A2^T + Q (small dense, Kronecker form)."""
    n1, n2 = A1.shape[0], A2.shape[0]
    vec = np.linalg.solve(np.eye(n1 * n2) - np.kron(A2, A1), Q.reshape(-1, order="F"))
    return vec.reshape(n1, n2, order="F")


def minimax_fir(models: list, ref_norm_sq: float, length: int, bound: float | None):
    """min_beta max_i J_i(beta) s.t. |beta_j| <= bound, for models [(R_i, c_i)]; (beta, value, status, seconds)."""
    beta, t = cp.Variable(length), cp.Variable()
    cons = []
    for R, c in models:
        w, V = np.linalg.eigh((R + R.T) / 2)
        root = V * np.sqrt(np.clip(w, 0.0, None))  # R = root root^T
        cons.append(cp.sum_squares(root.T @ beta) - 2 * c @ beta + ref_norm_sq <= t)
    if bound is not None:
        cons.append(cp.abs(beta) <= bound)
    problem = cp.Problem(cp.Minimize(t), cons)
    status, _, seconds = solve(problem, "FIR minimax")
    return beta.value.copy(), float(t.value), status, seconds
