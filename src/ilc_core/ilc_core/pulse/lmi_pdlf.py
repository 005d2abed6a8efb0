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
(22) is imposed in its equivalent linear form W > C P_i C^T (see the code).
Filter: [[A_F, B_F], [C_F, D_F]] = Z M^-1, M = [[L11^T, L31^T], [L13^T, L33]]  (24 corrected; the printed
M^-1 Z gives an unstable filter).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from ilc_core.pulse.sdp import FilterSolution, lmi_margin, psd, solve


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
    W = cp.Variable((1, 1))
    L11, L12, L22 = cp.Variable((n, n)), cp.Variable((n, n)), cp.Variable((n, n))
    L13, L31, L32, L33 = cp.Variable((n, 1)), cp.Variable((1, n)), cp.Variable((1, n)), cp.Variable((1, 1))
    Z11, Z12, Z21, Z22 = cp.Variable((n, n)), cp.Variable((n, 1)), cp.Variable((1, n)), cp.Variable((1, 1))
    S5 = cp.bmat([[L11 + L11.T, L11.T + L12], [L11 + L12.T, L22 + L22.T]])
    S7 = cp.bmat([[L31 + L13.T, L32 + L13.T]])
    Ct = vertices[0][3].reshape(1, -1)
    cons, Ps = [], []
    for At, Bs, Br, _ in vertices:
        Bs, Br = Bs.reshape(-1, 1), Br.reshape(-1, 1)
        P = cp.Variable((2 * n, 2 * n), symmetric=True)
        Ps.append(P)
        S4 = -cp.bmat([[Z11.T, Z21.T @ Bs.T + L12 @ At.T + L13 @ Br.T],
                       [Z11.T, Z21.T @ Bs.T + L22 @ At.T + L13 @ Br.T]])
        S6 = -cp.bmat([[Z12.T, Z22 @ Bs.T + L32 @ At.T + L33 @ Br.T]])
        cons.append(psd(cp.bmat([[P, S4.T, S6.T], [S4, S5 - P, S7.T], [S6, S7, 2 * L33 - 1]])))
        # (22) with S8 = P C^T, C = [0, Ct]: given P > 0 (the (1,1) block of (21)) it is equivalent to
        # W > S8^T P^-1 S8 = C P C^T = Ct P2 Ct^T, a linear inequality instead of a (2n+1) LMI
        cons.append(W >= Ct @ P[n:, n:] @ Ct.T)
    problem = cp.Problem(cp.Minimize(W[0, 0]), cons)
    status, solver, seconds = solve(problem, "Theorem 2")
    Z = np.block([[Z11.value, Z12.value], [Z21.value, Z22.value]])
    A_F, B_F, C_F, D_F, cond = recover(Z, L11.value, L13.value, L31.value, float(L33.value.item()))
    raw = {"Z": Z, "L11": L11.value, "L13": L13.value, "L31": L31.value, "L33": float(L33.value.item()),
           "analysis_point": analysis_point([P.value for P in Ps], L11.value, L12.value, L22.value, L13.value,
                                            L31.value, L32.value, float(L33.value.item()))}
    gamma = max([float(W.value.item())] + [float((Ct @ P.value[n:, n:] @ Ct.T).item()) for P in Ps])  # (22)
    return FilterSolution(A_F, B_F, C_F, D_F, gamma, status, seconds, solver, cond, lmi_margin(cons), raw)
