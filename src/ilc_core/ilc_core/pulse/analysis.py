"""Certificates for a fixed pulse: robust H2 analysis with one Lyapunov matrix per vertex and a full slack.

For a fixed system x(k+1) = A(Delta) x + B(Delta) d, e = C x (no feedthrough), affine in Delta with vertices
(A_i, B_i), and a rate 0 < rho <= 1: if P_i = P_i^T and one unstructured L = [[La, Lb], [Lc, Ld]] satisfy
    M_i = [[P_i, *, *], [-(La Ar_i^T + Lb B_i^T), La + La^T - P_i, *], [-(Lc Ar_i^T + Ld B_i^T), Lc + Lb^T,
          Ld + Ld^T - 1]] > 0,     Ar_i = A_i / rho                                   (eq. 27, L free)
then sum_{k>=1} rho^(-2(k-1)) e(k)^2 <= C P(Delta) C^T <= max_i C P_i C^T for every Delta of the polytope:
M_i is affine in (P_i, A_i, B_i) for the constant L, so it holds for P(Delta) = sum alpha_i P_i, and
[I; Ar^T; B^T]^T M [I; Ar^T; B^T] = P - Ar P Ar^T - B B^T > 0 (the slack terms vanish) bounds the weighted
Gramian (extraction 2.6, proof of Theorem 2). The certified number is max_i C P_i C^T at a point whose M_i
have smallest eigenvalue above LMI_MARGIN times their norm, checked in numpy on matrices built here (not on
the solver's expressions); the solver's objective is not used. The LMI is assembled in SCS's conic layout
directly (_conic_data, no cvxpy compilation) and solved by sdp.solve_conic.

A returned waveform is the filter's pulse response cut after K samples: u_K = F delta - q^-K F_tail delta with
F_tail = (A_F, A_F b, C_F, C_F b), b = A_F^(K-1) B_F. Its error is e_K = e_F - q^-K e_t, e_F = (H(Delta) F -
H_ref) delta (eq. 11) and e_t = H(Delta) F_tail delta, so for every Delta
    ||e_K||^2 = ||e_F||^2 - 2 sum_j e_F(K+j) e_t(j) + ||e_t||^2 <= gamma_F + 2 sigma tau + tau^2,
with gamma_F >= ||e_F||^2, tau >= ||e_t||, sigma >= ||e_F(K..)||: gamma_F and tau by the LMI at rho = 1, and
sigma <= ||y_ref(K..)|| + rho^(K-1) ||H(Delta) F delta||_rho (the weighted norm by the LMI at rho < 1; the
tail of a weighted sum), or sigma <= sqrt(gamma_F). On a single model the three numbers are computed exactly
(Lyapunov equations) and gamma_F still by the LMI.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import solve_discrete_lyapunov

from ilc_core.pulse.h2 import spectral_radius
from ilc_core.pulse.sdp import SolveError, lmi_constants, solve_conic, svec_position

LMI_MARGIN = 1e-12   # smallest eigenvalue of each M_i relative to its norm: ~100x the rounding of eigvalsh at n = 49
EPS = (1e-7, 1e-5)   # M_i >= eps I imposed in whitened units; the second eps if the first point does not verify
CROSS_RTOL = 1e-5    # skip the sigma LMI when the cross term with sigma = sqrt(gamma_F) is below this x gamma_F
RATE_STEPS = (0.5, 0.25, 0.75)  # candidate rates rho = r + s (1 - r), r = largest pole modulus at the vertices


class CertificateError(RuntimeError):
    """No analysis point passed the strict check."""


@dataclass(frozen=True)
class Bound:
    """A certified bound of a robust (weighted) H2 cost, with what certified it."""

    value: float      # max_i C P_i C^T (squared units of e per unit pulse)
    margin: float     # smallest lambda_min(M_i) / ||M_i||
    status: str
    solver: str
    seconds: float


@dataclass(frozen=True)
class WaveformCertificate:
    """The certified worst-case cost of the truncated waveform, gamma_F + 2 sigma tau + tau^2 (module doc)."""

    bound: float          # the certified number (design units)
    filter_bound: float   # gamma_F, the untruncated filter
    tail_input: float     # tau
    tail_error: float     # sigma
    rate: float           # rho of sigma (1.0: sigma = sqrt(gamma_F) or exact)
    margin: float         # smallest relative LMI margin of the LMIs used
    exact_tail: bool      # sigma, tau computed exactly (a single model)
    solver: str
    seconds: float


def _whitening(A: np.ndarray, B: np.ndarray):
    """T, T^-1 with T^-1 G T^-T = I for G the mean vertex Gramian (singular directions clipped at 1e-12)."""
    G = sum(solve_discrete_lyapunov(Ai, np.outer(Bi, Bi)) for Ai, Bi in zip(A, B)) / A.shape[0]
    w, V = np.linalg.eigh((G + G.T) / 2)
    w = np.maximum(w, w.max() * 1e-12)
    return V * np.sqrt(w), (V / np.sqrt(w)).T


def _matrices(A, B, P, La, Lb, Lc, Ld) -> list[np.ndarray]:
    """The M_i of the module doc at given values (numpy)."""
    out = []
    for Ai, Bi, Pi in zip(A, B, P):
        r21 = -(La @ Ai.T + np.outer(Lb, Bi))
        r31 = -(Lc @ Ai.T + Ld * Bi)
        r32 = Lc + Lb
        top = np.hstack([Pi, r21.T, r31[:, None]])
        mid = np.hstack([r21, La + La.T - Pi, r32[:, None]])
        low = np.concatenate([r31, r32, [2 * Ld - 1.0]])
        M = np.vstack([top, mid, low])
        out.append((M + M.T) / 2)
    return out


def robust_h2(A, B, C, rate: float = 1.0, what: str = "analysis", start=None) -> Bound:
    """Certified bound of sum_{k>=1} rate^(-2(k-1)) e(k)^2 over the polytope of (A_i, B_i), C constant.

    A (V, n, n), B (V, n), C (n,). ``start``: a candidate point (P_i list, La, Lb, Lc, Ld) of the LMI at rate 1 in
    these coordinates (e.g. Theorem 2's synthesis point, lmi_pdlf.analysis_point); if its M_i pass the strict
    check it is the certificate and no SDP is solved. CertificateError when no strictly feasible point is found."""
    t0 = time.perf_counter()
    Ar = np.asarray(A, dtype=float) / rate
    B, C = np.asarray(B, dtype=float), np.asarray(C, dtype=float)
    if max(spectral_radius(Ai) for Ai in Ar) >= 1.0:
        raise CertificateError(f"{what}: a vertex is not stable at rate {rate:.6g}")
    if not np.any(B) or not np.any(C):
        return Bound(0.0, np.inf, "zero output", "", time.perf_counter() - t0)  # e = 0 exactly
    if start is not None and rate == 1.0:
        P, La, Lb, Lc, Ld = start
        margin = min(np.linalg.eigvalsh(M)[0] / np.linalg.norm(M, 2) for M in _matrices(Ar, B, P, La, Lb, Lc, Ld))
        if margin > LMI_MARGIN:
            value = max(float(C @ Pi @ C) for Pi in P)
            return Bound(value, float(margin), "synthesis point verified", "synthesis", time.perf_counter() - t0)
    T, T_inv = _whitening(Ar, B)
    Aw, Bw, Cw = T_inv @ Ar @ T, B @ T_inv.T, C @ T
    scale = float(Cw @ Cw)  # the mean vertex cost (whitened Gramian I): the LMI is solved for e / sqrt(scale)
    Cw = Cw / np.sqrt(scale)
    n = Cw.size
    why = ""
    for eps in EPS:
        A_lmi, b_lmi, c_lmi = _conic_data(Aw, Bw, Cw, eps)
        try:
            x, status, solver, _ = solve_conic(A_lmi, b_lmi, c_lmi, len(Aw), [2 * n + 1] * len(Aw), what)
        except SolveError as exc:
            why = str(exc)
            continue
        Pv, La, Lb, Lc, Ld = _unpack(x, len(Aw), n)
        margin = min(np.linalg.eigvalsh(M)[0] / np.linalg.norm(M, 2) for M in _matrices(Aw, Bw, Pv, La, Lb, Lc, Ld))
        if margin > LMI_MARGIN:
            value = scale * max(float(Cw @ Pi @ Cw) for Pi in Pv)
            return Bound(value, float(margin), status, solver, time.perf_counter() - t0)
        why = f"the {solver} point ({status}) has LMI margin {margin:.2g} <= {LMI_MARGIN:g}"
    raise CertificateError(f"{what}: no strictly feasible point ({why})")


def _layout(V: int, n: int):
    """Variable offsets of x = [W, P_1..P_V (lower triangles, unscaled), La (row-major), Lb, Lc, Ld]."""
    tri = n * (n + 1) // 2
    P0 = 1
    La0 = P0 + V * tri
    Lb0 = La0 + n * n
    Lc0 = Lb0 + n
    return P0, La0, Lb0, Lc0, Lc0 + n, Lc0 + n + 1


def _conic_data(A, B, C, eps: float):
    """The LMI problem of robust_h2 in SCS's layout (ipm.py): min W s.t. W - C P_i C' >= 0 (V rows) and
    M_i(P_i, L) - eps I in S^(2n+1)_+ (module doc, eq. 27) as s = b - A x. Entries of M_i are listed in its lower
    triangle as (row, column, variable, coefficient); svec scales off-diagonals by sqrt 2."""
    V, n = A.shape[0], A.shape[1]
    N = 2 * n + 1
    P0, La0, Lb0, Lc0, Ld0, m = _layout(V, n)
    pi, pj = np.tril_indices(n)                       # P entry (p, q), p >= q, variable P0 + tri index
    p_var = np.arange(pi.size)
    r, k = np.divmod(np.arange(n * n), n)             # La entry (r, k)
    eye = np.arange(n)
    rows, cols, vals = [], [], []
    for v in range(V):
        Ai, Bi = A[v], B[v]
        ent = [  # (row, col, variable, coefficient) with row >= col
            (pi, pj, P0 + v * pi.size + p_var, np.ones(pi.size)),              # P_i in block 11
            (n + pi, n + pj, P0 + v * pi.size + p_var, -np.ones(pi.size)),    # -P_i in block 22
            (np.repeat(n + r, n), np.tile(eye, n * n), np.repeat(La0 + r * n + k, n),
             -Ai[np.tile(eye, n * n), np.repeat(k, n)]),                      # -(La A_i')[r, c] = -La[r, k] A_i[c, k]
            (n + np.maximum(r, k), n + np.minimum(r, k), La0 + r * n + k, np.where(r == k, 2.0, 1.0)),  # La + La'
            (np.repeat(n + eye, n), np.tile(eye, n), np.repeat(Lb0 + eye, n), -np.tile(Bi, n)),  # -(Lb B_i')
            (np.full(n, 2 * n), n + eye, Lb0 + eye, np.ones(n)),                # Lb' in block 32
            (np.full(n * n, 2 * n), np.tile(eye, n), np.repeat(Lc0 + eye, n),
             -Ai[np.tile(eye, n), np.repeat(eye, n)]),                        # -(Lc A_i')[c] = -Lc[k] A_i[c, k]
            (np.full(n, 2 * n), n + eye, Lc0 + eye, np.ones(n)),                # Lc in block 32
            (np.full(n, 2 * n), eye, np.full(n, Ld0), -Bi),                     # -(Ld B_i')
            (np.array([2 * n]), np.array([2 * n]), np.array([Ld0]), np.array([2.0])),  # Ld + Ld'
        ]
        a, b_, var, coef = (np.concatenate(part) for part in zip(*ent))
        svec, weight = svec_position(a, b_, N)
        rows.append(V + v * N * (N + 1) // 2 + svec)
        cols.append(var)
        vals.append(-weight * coef)                                            # s = b - A x
        p_scale = np.where(pi == pj, 1.0, 2.0) * C[pi] * C[pj]                 # C P C' over the lower triangle
        rows.append(np.concatenate([[v], np.full(pi.size, v)]))
        cols.append(np.concatenate([[0], P0 + v * pi.size + p_var]))
        vals.append(np.concatenate([[-1.0], p_scale]))                          # s = W - C P_i C'
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    A_lmi = sp.csr_matrix((vals, (rows, cols)), shape=(V + V * N * (N + 1) // 2, m))   # duplicates summed
    b_lmi = lmi_constants(V, N, eps)                                          # -eps I, the -1 of Ld + Ld' - 1
    c_lmi = np.zeros(m)
    c_lmi[0] = 1.0
    return A_lmi, b_lmi, c_lmi


def _unpack(x: np.ndarray, V: int, n: int):
    """(P_1..P_V, La, Lb, Lc, Ld) from the variables of _conic_data."""
    P0, La0, Lb0, Lc0, Ld0, _ = _layout(V, n)
    tri = n * (n + 1) // 2
    pi, pj = np.tril_indices(n)
    P = []
    for v in range(V):
        Pv = np.zeros((n, n))
        Pv[pi, pj] = Pv[pj, pi] = x[P0 + v * tri:P0 + (v + 1) * tri]
        P.append(Pv)
    return P, x[La0:Lb0].reshape(n, n), x[Lb0:Lc0], x[Lc0:Ld0], float(x[Ld0])


def error_systems(F, A_S, B_S, C_S, ref):
    """Vertices of eq. (11) for a fixed filter F = (A_F, B_F, C_F, D_F): state [x_F; x_S; x_R], e = y - y_ref.

    A_S (V, n_s, n_s), B_S (V, n_s); ref = (A_R, B_R, C_R). Returns A (V, n_e, n_e), B (V, n_e), C (n_e,)."""
    A_F, B_F, C_F, D_F = F
    A_R, B_R, C_R = ref
    nf, ns, nr = A_F.shape[0], C_S.size, A_R.shape[0]
    V = A_S.shape[0]
    A = np.zeros((V, nf + ns + nr, nf + ns + nr))
    A[:, :nf, :nf] = A_F
    A[:, nf:nf + ns, :nf] = np.einsum("vi,j->vij", B_S, C_F)
    A[:, nf:nf + ns, nf:nf + ns] = A_S
    A[:, nf + ns:, nf + ns:] = A_R
    B = np.concatenate([np.broadcast_to(B_F, (V, nf)), B_S * D_F, np.broadcast_to(B_R, (V, nr))], axis=1)
    return A, B, np.concatenate([np.zeros(nf), C_S, -C_R])


def cascade_systems(F, A_S, B_S, C_S):
    """Vertices of H(Delta) F (no reference): state [x_F; x_S], output y."""
    return error_systems(F, A_S, B_S, C_S, (np.zeros((0, 0)), np.zeros(0), np.zeros(0)))


def tail_filter(F, length: int):
    """F_tail with u_K = F delta - q^-K F_tail delta, K = length >= 1 (module doc)."""
    A_F, B_F, C_F, _ = F
    b = np.linalg.matrix_power(A_F, length - 1) @ B_F
    return A_F, A_F @ b, C_F, float(C_F @ b)


def _exact(A, B, C) -> float:
    """||e||^2 of one system (Gramian)."""
    return float(C @ solve_discrete_lyapunov(A, np.outer(B, B)) @ C)


def _exact_tail_error(A, B, C, length: int) -> float:
    """sum_{k >= K} e(k)^2 = x(K)^T P_o x(K), x(K) = A^(K-1) B (one system)."""
    x = np.linalg.matrix_power(A, length - 1) @ B
    return float(x @ solve_discrete_lyapunov(A.T, np.outer(C, C)) @ x)


def certify_waveform(F, A_S, B_S, C_S, ref, length: int, start=None) -> WaveformCertificate:
    """The certificate of the module doc for the first ``length`` samples of F's pulse response, over the
    polytope of vertex plants (A_S (V, n_s, n_s), B_S (V, n_s)); design units. ``start``: a candidate analysis
    point of F's error system (robust_h2), e.g. the synthesis point of Theorem 2. CertificateError if it fails."""
    t0 = time.perf_counter()
    A_e, B_e, C_e = error_systems(F, A_S, B_S, C_S, ref)
    main = robust_h2(A_e, B_e, C_e, what="analysis of the filter", start=start)
    tail = tail_filter(F, length)
    A_t, B_t, C_t = cascade_systems(tail, A_S, B_S, C_S)
    margins, solver = [main.margin], main.solver
    if A_S.shape[0] == 1:
        tau = np.sqrt(max(_exact(A_t[0], B_t[0], C_t), 0.0))
        sigma = np.sqrt(max(_exact_tail_error(A_e[0], B_e[0], C_e, length), 0.0))
        rate, exact = 1.0, True
    else:
        tau_b = robust_h2(A_t, B_t, C_t, what="analysis of the truncated tail")
        tau, exact = np.sqrt(tau_b.value), False
        margins.append(tau_b.margin)
        sigma, rate, margin = _tail_error(F, A_S, B_S, C_S, ref, length, main.value, tau)
        margins += [margin] if margin is not None else []
    bound = main.value + 2 * sigma * tau + tau * tau
    return WaveformCertificate(float(bound), main.value, float(tau), float(sigma), rate, float(min(margins)), exact,
                               solver, time.perf_counter() - t0)


def _tail_error(F, A_S, B_S, C_S, ref, length, gamma_F, tau):
    """(sigma, rho, margin) of the module doc: the best certified candidate rate, or sqrt(gamma_F) (rho = 1,
    margin None) when the cross term is negligible with it or no rate certifies."""
    sigma, best = np.sqrt(gamma_F), (np.sqrt(gamma_F), 1.0, None)
    if 2 * sigma * tau <= CROSS_RTOL * gamma_F:
        return best
    A_R, B_R, C_R = ref
    ref_tail = np.sqrt(max(_exact_tail_error(A_R, B_R, C_R, length), 0.0))
    A_c, B_c, C_c = cascade_systems(F, A_S, B_S, C_S)
    r = max(spectral_radius(Ai) for Ai in A_c)
    # rank the candidate rates by the exact vertex values, certify the most promising first
    candidates = sorted((r + s * (1 - r) for s in RATE_STEPS),
                        key=lambda rho: rho ** (length - 1) * np.sqrt(max(_exact(Ai / rho, Bi, C_c)
                                                                          for Ai, Bi in zip(A_c, B_c))))
    for rho in candidates:
        try:
            weighted = robust_h2(A_c, B_c, C_c, rate=rho, what="analysis of the error after the cut")
        except CertificateError:
            continue
        sigma = ref_tail + rho ** (length - 1) * np.sqrt(weighted.value)
        if sigma < best[0]:
            best = (sigma, rho, weighted.margin)
        break
    return best
