"""Squared H2 norms of discrete-time systems by Gramians, single and batched over a polytope.

For x(k+1) = A x(k) + B d(k), e(k) = C x(k) + D d(k) with A Schur, the pulse-response energy is
||G||_2^2 = sum_k e(k)^2 = C P C^T + D D^T with P = A P A^T + B B^T (controllability Gramian,
extraction 2.1). Costs are in the squared units of e per unit pulse.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import schur, solve_discrete_lyapunov


def spectral_radius(A) -> float:
    A = np.atleast_2d(np.asarray(A, dtype=float))
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def h2_norm_sq(A, B, C, D=0.0) -> float:
    """||C (qI - A)^-1 B + D||_2^2 of a SISO system; inf when A is not Schur."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(-1, 1)
    C = np.asarray(C, dtype=float).reshape(1, -1)
    if spectral_radius(A) >= 1.0:
        return float("inf")
    P = solve_discrete_lyapunov(A, B @ B.T)
    return float((C @ P @ C.T).item() + float(D) ** 2)


def _batched_lyapunov(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P = A P A^T + Q for a batch A (G, n, n), Q (G, n, n), by the Kronecker form (small n)."""
    g, n, _ = A.shape
    kron = np.einsum("gij,gkl->gikjl", A, A).reshape(g, n * n, n * n)
    vec = np.linalg.solve(np.eye(n * n) - kron, Q.reshape(g, n * n, 1))
    return vec.reshape(g, n, n)


def generator_costs(gen, A_S: np.ndarray, B_S: np.ndarray, C_S: np.ndarray) -> np.ndarray:
    """Squared H2 norm of e = y - y_ref for a batch of plants driven by one pulse generator.

    ``gen`` = (A_z, B_z, C_u, D_u, C_r): z(k+1) = A_z z + B_z d, u = C_u z + D_u d, y_ref = C_r z,
    the filter F and the reference H_ref stacked (fixed); plants x_S(k+1) = A_S x_S + B_S u,
    y = C_S x_S, A_S (G, n, n), B_S (G, n). Gramian of [z; x_S] by blocks: P_zz once, P_zs by a
    column recursion on the complex Schur form of A_z (batched n x n solves), P_ss by the Kronecker
    form. Returns (G,) costs; inf where a plant or A_z is not Schur.
    """
    A_z, B_z, C_u, D_u, C_r = (np.asarray(x, dtype=float) for x in gen)
    B_z, C_u, C_r = B_z.reshape(-1), C_u.reshape(-1), C_r.reshape(-1)
    g, n, _ = A_S.shape
    out = np.full(g, np.inf)
    if spectral_radius(A_z) >= 1.0:
        return out
    stable = np.max(np.abs(np.linalg.eigvals(A_S)), axis=1) < 1.0
    if not np.any(stable):
        return out
    A, B = A_S[stable], B_S[stable]
    P_zz = solve_discrete_lyapunov(A_z, np.outer(B_z, B_z))
    r = C_u @ P_zz @ A_z.T + D_u * B_z  # P_zs = A_z P_zs A_S^T + r^T B_S^T
    T, U = schur(A_z, output="complex")
    nz = T.shape[0]
    c = np.einsum("i,gj->gij", U.conj().T @ r, B)  # U^H r^T B^T, (G, nz, n)
    Y = np.zeros_like(c)
    At = np.swapaxes(A, 1, 2).astype(complex)
    eye = np.eye(n)
    for i in range(nz - 1, -1, -1):  # Y_i (I - T_ii A^T) = (sum_{j>i} T_ij Y_j) A^T + c_i
        acc = np.einsum("j,gjk->gk", T[i, i + 1:], Y[:, i + 1:, :]) if i + 1 < nz else 0.0
        rhs = np.einsum("gk,gkl->gl", acc, At) + c[:, i, :] if i + 1 < nz else c[:, i, :]
        lhs = eye - T[i, i] * At
        Y[:, i, :] = np.linalg.solve(np.swapaxes(lhs, 1, 2), rhs[..., None])[..., 0]
    P_zs = np.real(np.einsum("ij,gjk->gik", U, Y))  # (G, nz, n)
    sigma = C_u @ P_zz @ C_u + D_u * D_u
    M = np.einsum("gij,gkj,k->gi", A, P_zs, C_u)  # A P_sz C_u^T
    Q = np.einsum("gi,gj->gij", M, B)
    Q = Q + np.swapaxes(Q, 1, 2) + sigma * np.einsum("gi,gj->gij", B, B)
    P_ss = _batched_lyapunov(A, Q)
    C_S = np.asarray(C_S, dtype=float).reshape(-1)
    cost = C_r @ P_zz @ C_r - 2.0 * np.einsum("i,gik,k->g", C_r, P_zs, C_S) + np.einsum("i,gij,j->g", C_S, P_ss, C_S)
    out[stable] = cost
    return out


def output_energy(u, A_S: np.ndarray, B_S: np.ndarray, C_S: np.ndarray) -> np.ndarray:
    """sum_k y(k)^2 of y = h * u for a finite waveform u and a batch of Schur plants (exact, infinite horizon).

    With h(k) = C_S A_S^(k-1) B_S the energy is sum_t w(t) r(t), r(t) = C_S A_S^t P C_S^T the autocorrelation of
    h (P = A_S P A_S^T + B_S B_S^T), w(0) = sum u^2 and w(t) = 2 sum_k u(k) u(k+t) that of u. It is evaluated on
    the eigendecomposition of A_S, r(t) = sum_i a_i lambda_i^t, as sum_i a_i W(lambda_i) with the polynomial
    W(z) = sum_t w(t) z^t; plants whose eigenvectors are ill-conditioned are simulated."""
    u = np.asarray(u, dtype=float)
    C_S = np.asarray(C_S, dtype=float).reshape(-1)
    lam, V = np.linalg.eig(A_S)
    P = _batched_lyapunov(A_S, np.einsum("gi,gj->gij", B_S, B_S))
    auto = np.correlate(u, u, mode="full")[u.size - 1:]
    auto[1:] *= 2.0
    good = np.linalg.cond(V) < 1e8
    acc = np.empty(A_S.shape[0])
    if np.any(good):
        left = np.einsum("i,gij->gj", C_S, V[good])                       # C_S V
        right = np.linalg.solve(V[good], (P[good] @ C_S)[..., None])[..., 0]  # V^-1 P C_S^T
        acc[good] = np.real(np.sum(left * right * _polyval(lam[good], auto), axis=1))
    if not np.all(good):
        acc[~good] = _simulated_energy(u, A_S[~good], B_S[~good], P[~good], C_S)
    return acc


def waveform_costs(u, ref, A_S: np.ndarray, B_S: np.ndarray, C_S: np.ndarray) -> np.ndarray:
    """Squared H2 norm of e = y - y_ref for a finite waveform u (K samples) and a batch of plants (exact).

    ``ref`` = (A_R, B_R, C_R), the reference y_ref = C_R A_R^(k-1) B_R. sum_k e(k)^2 = output_energy(u)
    - 2 C_R U_R X C_S^T + ||H_ref||^2 with X = A_R X A_S^T + B_R B_S^T and U_R = sum_j u(j) A_R^j (the FIR
    cost of fir.py). inf for plants that are not Schur.
    """
    A_R, B_R, C_R = (np.asarray(x, dtype=float) for x in ref)
    B_R, C_R, C_S = B_R.reshape(-1), C_R.reshape(-1), np.asarray(C_S, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float)
    g, n, _ = A_S.shape
    out = np.full(g, np.inf)
    stable = np.max(np.abs(np.linalg.eigvals(A_S)), axis=1) < 1.0
    if not np.any(stable) or spectral_radius(A_R) >= 1.0:
        return out
    A, B = A_S[stable], B_S[stable]
    m = A_R.shape[0]
    # X = A_R X A_S^T + Q, vec (column-major): (I - A_S kron A_R) vec X = vec Q
    kron = np.einsum("gac,bd->gabcd", A, A_R).reshape(A.shape[0], n * m, n * m)
    q = np.einsum("b,ga->gab", B_R, B).reshape(A.shape[0], n * m)
    X = np.swapaxes(np.linalg.solve(np.eye(n * m) - kron, q[..., None])[..., 0].reshape(-1, n, m), 1, 2)
    U_R = np.zeros((m, m))
    for value in u[::-1]:  # Horner: U_R = sum_j u(j) A_R^j
        U_R = U_R @ A_R + value * np.eye(m)
    cross = np.einsum("i,ij,gjk,k->g", C_R, U_R, X, C_S)
    ref_sq = float(C_R @ solve_discrete_lyapunov(A_R, np.outer(B_R, B_R)) @ C_R)
    out[stable] = output_energy(u, A, B, C_S) - 2.0 * cross + ref_sq
    return out


def sample_costs(u, samples, A_S: np.ndarray, B_S: np.ndarray, C_S: np.ndarray) -> np.ndarray:
    """sum_k (y(k) - s(k))^2 for reference samples s (s(k) = 0 beyond them), y = h * u (exact, infinite horizon).

    The cost against the samples a user gave, not against their realisation: output_energy(u) - 2 y.s + s.s
    with y(0..L-1) simulated. Batched over Schur plants A_S (G, n, n), B_S (G, n)."""
    u, s = np.asarray(u, dtype=float), np.asarray(samples, dtype=float)
    C_S = np.asarray(C_S, dtype=float).reshape(-1)
    drive = np.zeros(s.size)
    drive[: min(u.size, s.size)] = u[: s.size]
    x = np.zeros(B_S.shape)
    y = np.empty((A_S.shape[0], s.size))
    for k, value in enumerate(drive):
        y[:, k] = x @ C_S
        x = np.einsum("gij,gj->gi", A_S, x) + B_S * value
    return output_energy(u, A_S, B_S, C_S) - 2.0 * (y @ s) + float(s @ s)


def _polyval(z: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """sum_t c(t) z^t elementwise (Horner)."""
    acc = np.zeros_like(z)
    for c in coefficients[::-1]:
        acc = acc * z + c
    return acc


def _simulated_energy(u, A, B, P, C_S) -> np.ndarray:
    """sum_k y(k)^2 of y = h * u for a batch of plants: K simulated samples plus the Gramian tail."""
    x = np.zeros(B.shape)
    acc = np.zeros(A.shape[0])
    for value in u:
        y = x @ C_S
        acc += y * y
        x = np.einsum("gij,gj->gi", A, x) + B * value
    P_o = _batched_lyapunov(np.swapaxes(A, 1, 2), np.broadcast_to(np.outer(C_S, C_S), A.shape).copy())
    return acc + np.einsum("gi,gij,gj->g", x, P_o, x)
