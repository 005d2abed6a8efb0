"""From a rational pulse filter to a finite waveform: pulse response, truncation, tail energy.

u(k) = F(q) delta(k): u(0) = D_F, u(k) = C_F A_F^(k-1) B_F for k >= 1 (eq. 10). The filter's response
is infinite; it is truncated to K samples and the energy left out, sum_{k >= K} u(k)^2 =
x(K)^T P_o x(K) with x(K) = A_F^(K-1) B_F and P_o = A_F^T P_o A_F + C_F^T C_F, is reported
(extraction A11).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov


@dataclass(frozen=True)
class Waveform:
    samples: np.ndarray   # u(0..K-1) [V]
    tail_energy: float    # sum_{k >= K} u(k)^2 [V^2]
    total_energy: float   # sum_k u(k)^2 [V^2]

    @property
    def tail_fraction(self) -> float:
        return self.tail_energy / self.total_energy if self.total_energy > 0 else 0.0


def truncate(A, B, C, D, length: int) -> Waveform:
    """The first ``length`` samples of the pulse response of (A, B, C, D) and the exact tail energy."""
    A, B, C = (np.asarray(x, dtype=float) for x in (A, B, C))
    u = np.empty(length)
    u[0] = D
    x = B.copy()
    for k in range(1, length):
        u[k] = C @ x
        x = A @ x
    P_o = solve_discrete_lyapunov(A.T, np.outer(C, C))
    tail = float(x @ P_o @ x) if length > 0 else 0.0
    total = float(D * D + B @ P_o @ B)
    return Waveform(u, max(tail, 0.0), total)
