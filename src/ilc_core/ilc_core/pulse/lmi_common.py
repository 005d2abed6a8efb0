"""Lemma 1 (nominal, exact) and Theorem 1 (robust, common Lyapunov matrix) of Khalate et al.

Variables W, Q = Q^T, Z = Z^T, At_F, B_F, Ct_F, D_F; P = [[Q-Z, Q-Z], [Q-Z, Q]] (eq. 17). For each
vertex i (Lemma 1: the nominal model only):
    [[P, S1_i, S2_i], [*, P, 0], [*, *, I]] > 0,   [[W, S3], [*, P]] > 0,   min trace W   (eq. 16, 19)
    S1_i = [[At_F, At_F], [Bt_S,i Ct_F + At_i (Q-Z), Bt_S,i Ct_F + At_i Q]]   (S1 = A P, corrected 17/20)
    S2_i = [B_F; Bt_S,i D_F + Bt_R],   S3 = [Ct (Q-Z), Ct Q]
The second LMI is imposed in its equivalent linear form (see the code).
Recovery: A_F = At_F (Q-Z)^-1, C_F = Ct_F (Q-Z)^-1 (extraction 2.4).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from ilc_core.pulse.sdp import FilterSolution, lmi_margin, psd, solve


def common_lyapunov(vertices: list, what: str = "Theorem 1") -> FilterSolution:
    """Solve eq. (19)-(20) for the augmented vertex plants [(At_i, Bt_S,i, Bt_R, Ct)]; one vertex = Lemma 1."""
    n = vertices[0][0].shape[0]
    W = cp.Variable()
    Q, Z = cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True)
    AtF, BF = cp.Variable((n, n)), cp.Variable((n, 1))
    CtF, DF = cp.Variable((1, n)), cp.Variable((1, 1))
    X = Q - Z
    P = cp.bmat([[X, X], [X, Q]])
    Ct = vertices[0][3].reshape(1, -1)
    # [[W, S3], [S3^T, P]] > 0 with S3 = C P, C = [0, Ct], is W > C P C^T = Ct Q Ct^T given P > 0 (the
    # (1,1) block of the first LMI): a linear inequality instead of a (2n+1) LMI
    cons = [W >= Ct @ Q @ Ct.T]
    zero = np.zeros((2 * n, 1))
    for At, Bs, Br, _ in vertices:
        Bs, Br = Bs.reshape(-1, 1), Br.reshape(-1, 1)
        S1 = cp.bmat([[AtF, AtF], [Bs @ CtF + At @ X, Bs @ CtF + At @ Q]])
        S2 = cp.bmat([[BF], [Bs @ DF + Br]])
        cons.append(psd(cp.bmat([[P, S1, S2], [S1.T, P, zero], [S2.T, zero.T, np.eye(1)]])))
    problem = cp.Problem(cp.Minimize(W), cons)
    status, solver, seconds = solve(problem, what)
    Xv = X.value
    A_F = np.linalg.solve(Xv.T, AtF.value.T).T
    C_F = np.linalg.solve(Xv.T, CtF.value.T).T
    gamma = max(float(W.value), float((Ct @ Q.value @ Ct.T).item()))  # the bound its P gives (eq. 16: W > C P C^T)
    return FilterSolution(A_F, BF.value.reshape(-1), C_F.reshape(-1), float(DF.value.item()), gamma,
                          status, seconds, solver, float(np.linalg.cond(Xv)), lmi_margin(cons))
