"""The channel polytope and the generalised plant in design coordinates.

Each vertex TF b(q)/a(q) is realised in observer-canonical form, in which the coefficients enter
A and B affinely and C is constant; a convex combination of vertex TFs (coefficient-wise) is then
the same convex combination of vertex (A_S, B_S), eq. (7). Numerics (extraction 2.8, step 2):
the plant is scaled by kappa = 1/||H_nom||_2 and the reference by 1/||H_ref||_2 so that both have
unit H2 norm, and each is put in balanced coordinates; the SAME balancing transform is applied to
every vertex, which keeps the polytope affine. A filter F_s designed in these coordinates is the
physical filter F = (||H_ref|| kappa) F_s, and every physical cost is ||H_ref||^2 times the scaled one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from ilc_core.pulse.h2 import h2_norm_sq
from ilc_core.pulse.reference import Reference


def observer_canonical(num: np.ndarray, den: np.ndarray):
    """Batched observer-canonical (A, B, C) of strictly proper, monic TFs.

    num, den: (G, m+1) in descending powers of q, num[:, 0] = 0. A[:, :, 0] = -a_1..a_m,
    A[:, i, i+1] = 1, B = b_1..b_m, C = e_1.
    """
    num, den = np.atleast_2d(num), np.atleast_2d(den)
    g, m1 = den.shape
    m = m1 - 1
    A = np.zeros((g, m, m))
    A[:, :, 0] = -den[:, 1:]
    A[:, np.arange(m - 1), np.arange(1, m)] = 1.0
    B = num[:, 1:].copy()
    C = np.zeros(m)
    C[0] = 1.0
    return A, B, C


def balancing(A, B, C):
    """(T, T_inv) of the balanced realisation of a stable minimal (A, B, C) (square-root method)."""
    Wc = solve_discrete_lyapunov(A, np.outer(B, B))
    Wo = solve_discrete_lyapunov(A.T, np.outer(C, C))
    Lc = np.linalg.cholesky((Wc + Wc.T) / 2)
    Lo = np.linalg.cholesky((Wo + Wo.T) / 2)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    root = np.sqrt(s)
    T = Lc @ Vt.T / root
    T_inv = (U / root).T @ Lo.T
    return T, T_inv


@dataclass
class DesignModel:
    """Vertex plants and reference in scaled, balanced design coordinates."""

    A_S: np.ndarray     # (V, n_s, n_s) vertex plants
    B_S: np.ndarray     # (V, n_s)
    C_S: np.ndarray     # (n_s,)
    A_S0: np.ndarray    # nominal plant
    B_S0: np.ndarray
    A_R: np.ndarray     # reference (unit H2 norm)
    B_R: np.ndarray
    C_R: np.ndarray
    kappa: float        # plant scale 1/||H_nom||_2
    ref_norm_sq: float  # ||H_ref||_2^2 [(m/s)^2]
    T: np.ndarray       # plant balancing: x_canonical = T x_design
    T_inv: np.ndarray
    realisation: Callable = observer_canonical  # (num, den) batch -> (A, B, C)

    @property
    def input_scale(self) -> float:
        """u_phys = input_scale * u_design [V per design unit]."""
        return float(np.sqrt(self.ref_norm_sq) * self.kappa)

    @property
    def n(self) -> int:
        """n = dim A_tilde = n_s + n_R, the filter order (eq. 11)."""
        return self.A_S.shape[1] + self.A_R.shape[0]

    def plants(self, num: np.ndarray, den: np.ndarray):
        """Design-coordinate (A_S, B_S) of a batch of TFs (G, m+1) with this model's transform."""
        A, B, _ = self.realisation(num, den)
        return self.T_inv @ A @ self.T, (B * self.kappa) @ self.T_inv.T

    def augmented(self, A_S: np.ndarray, B_S: np.ndarray):
        """(A_tilde, B_tilde_S, B_tilde_R, C_tilde) of G for one plant: blkdiag(A_S, A_R), [B_S; 0], [0; B_R],
        [C_S, -C_R] (Sec. III-A)."""
        ns, nr = A_S.shape[0], self.A_R.shape[0]
        At = np.zeros((ns + nr, ns + nr))
        At[:ns, :ns], At[ns:, ns:] = A_S, self.A_R
        Bs = np.concatenate([B_S, np.zeros(nr)])
        Br = np.concatenate([np.zeros(ns), self.B_R])
        Ct = np.concatenate([self.C_S, -self.C_R])
        return At, Bs, Br, Ct


def build_model(num, den, vnum, vden, reference: Reference, realisation: Callable | None = None) -> DesignModel:
    """Scale and balance the nominal plant and the reference; map the vertices with the same T.

    ``realisation`` maps TF batches to affinely parameterised (A, B, C) with constant C (default
    observer_canonical); it changes the conservatism of Theorems 1 and 2, not Lemma 1 (see docs/pulse.md).
    """
    realisation = realisation or observer_canonical
    A0, B0, C0 = realisation(num, den)
    A0, B0 = A0[0], B0[0]
    kappa = 1.0 / np.sqrt(h2_norm_sq(A0, B0, C0))
    T, T_inv = balancing(A0, kappa * B0, C0)
    ref_norm_sq = reference.norm_sq
    B_r = reference.B / np.sqrt(ref_norm_sq)
    Tr, Tr_inv = balancing(reference.A, B_r, reference.C)
    model = DesignModel(np.empty(0), np.empty(0), C0 @ T, T_inv @ A0 @ T, T_inv @ (kappa * B0),
                        Tr_inv @ reference.A @ Tr, Tr_inv @ B_r, reference.C @ Tr, kappa, ref_norm_sq, T, T_inv,
                        realisation)
    model.A_S, model.B_S = model.plants(vnum, vden)
    return model
