"""Zero-order-hold discretisation of a continuous state-space model.

With the input held constant over each sample interval T, x((k+1)T) = Ad x(kT) + Bd u(k) with

    Ad = e^{A T},   Bd = (integral_0^T e^{A s} ds) B,

both read off one matrix exponential of the augmented matrix (C. F. Van Loan, "Computing integrals
involving the matrix exponential", IEEE TAC 23(3), 1978):

    expm([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]].

C and D are unchanged by the hold.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from scipy.linalg import expm


def zoh(A, B, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold equivalent (Ad, Bd) of x' = A x + B u at sample time T.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous state matrix [1/s].
    B : array_like, shape (n, m) or (n,)
        Continuous input matrix [state units / (input units s)].
    T : float
        Sample time [s], finite and > 0.

    Returns
    -------
    Ad : ndarray, shape (n, n)
        e^{A T} (dimensionless).
    Bd : ndarray, shape (n, m)
        (integral_0^T e^{A s} ds) B [state units / input units].

    Raises
    ------
    ValueError
        For non-square A, a B with a different number of rows, non-finite entries or T <= 0.
    """
    A = np.atleast_2d(np.asarray(A, dtype=np.float64))
    B = np.asarray(B, dtype=np.float64)
    B = B.reshape(-1, 1) if B.ndim == 1 else B
    n = A.shape[0]
    if A.shape != (n, n) or B.ndim != 2 or B.shape[0] != n:
        raise ValueError(f"zoh: A must be (n, n) and B (n, m); got A{A.shape}, B{B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError("zoh: A and B must be finite")
    if isinstance(T, bool) or not (isinstance(T, numbers.Real) and math.isfinite(T) and T > 0):
        raise ValueError(f"zoh: sample time must be a finite number > 0 [s], got {T!r}")
    m = B.shape[1]
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = A
    augmented[:n, n:] = B
    E = expm(augmented * T)  # [[Ad, Bd], [0, I]]
    return E[:n, :n].copy(), E[:n, n:].copy()
