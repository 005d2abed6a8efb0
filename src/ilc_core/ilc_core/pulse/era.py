"""Eigensystem realisation (Ho-Kalman) of a sampled pulse response (extraction 4.2, step 4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Realisation:
    A: np.ndarray       # (n, n)
    B: np.ndarray       # (n,)
    C: np.ndarray       # (n,)
    fit_error: float    # ||y - y_hat||_2 / ||y||_2 over the given samples (y_hat(0) = 0, D = 0)
    singular_values: np.ndarray


def pulse_response(A, B, C, n_samples: int) -> np.ndarray:
    """y(0) = 0, y(k) = C A^(k-1) B for k = 1..n_samples-1 (strictly proper)."""
    y, x = np.zeros(n_samples), np.asarray(B, dtype=float).copy()
    for k in range(1, n_samples):
        y[k] = C @ x
        x = A @ x
    return y


def era(y, order: int, hankel_size: int | None = None) -> Realisation:
    """Realise the samples y(k) (Markov parameters M_j = y(j), j >= 1) with state order ``order``.

    H0[i, j] = M_(i+j+1), H1[i, j] = M_(i+j+2) (square, ``hankel_size``, default as large as the data
    allows up to 120); H0 = U S V^T truncated to ``order``; A = S^-1/2 U^T H1 V S^-1/2,
    B = first column of S^1/2 V^T, C = first row of U S^1/2. Raises ValueError if too few samples.
    """
    y = np.asarray(y, dtype=float)
    size = min(hankel_size or 120, (y.size - 2) // 2)
    if size < order:
        raise ValueError(f"{y.size} samples are too few for an order-{order} realisation")
    idx = np.arange(size)[:, None] + np.arange(size)[None, :]
    H0, H1 = y[idx + 1], y[idx + 2]
    U, singular_values, Vt = np.linalg.svd(H0)
    if singular_values[order - 1] <= singular_values[0] * 1e-14:
        raise ValueError(f"the reference has numerical rank below {order}; lower the reference order")
    U, s, Vt = U[:, :order], singular_values[:order], Vt[:order]
    root = np.sqrt(s)
    A = (U.T @ H1 @ Vt.T) / root[:, None] / root[None, :]
    B = root * Vt[:, 0]
    C = U[0, :] * root
    fit = pulse_response(A, B, C, y.size)
    err = float(np.linalg.norm(y - fit) / np.linalg.norm(y))
    return Realisation(A, B, C, err, singular_values)
