"""Heaviside logical states, selectors and the closed form of a piecewise model.

All functions accept CasADi symbols (SX/MX) or numbers and return CasADi expressions.
The Heaviside step is H(0) = 1 (Spiegel eq. 3.4; CasADi's own ``heaviside`` gives 0.5 at 0,
extraction A14), built from ``casadi.ge`` so that its derivative is 0 almost everywhere.
Selectors are products of equality indicators instead of the literal 0^||.|| of eq. 3.5 /
5.4, whose automatic derivative involves log 0.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np


def heaviside(x):
    """Element-wise Heaviside step with H(0) = 1 (eq. 3.4)."""
    return ca.ge(x, 0)


def logical_state(P, beta, z):
    """Logical state delta = H(P z - beta) of eq. 3.4 / 5.5.

    Parameters
    ----------
    P : array_like, shape (n_P, n_z)
        Hyperplane normals, one row per hyperplane (eq. 3.3).
    beta : array_like, shape (n_P,)
        Hyperplane offsets.
    z : casadi expression, shape (n_z, 1)
        The switching argument ([x; u] in Ch. 3, x in Ch. 5).
    """
    P = np.atleast_2d(np.asarray(P, dtype=float))
    beta = np.asarray(beta, dtype=float).reshape(-1, 1)
    if P.shape[0] != beta.shape[0]:
        raise ValueError(f"P has {P.shape[0]} rows but beta has {beta.shape[0]} entries")
    return heaviside(ca.mtimes(ca.DM(P), z) - ca.DM(beta))


def signature_indicator(delta, signature: Sequence[int]):
    """1 if the logical state equals ``signature`` exactly, else 0 (one factor of eq. 3.5)."""
    sig = np.asarray(signature, dtype=float).ravel()
    if delta.shape[0] != sig.size:
        raise ValueError(f"signature has {sig.size} entries, logical state has {delta.shape[0]}")
    out = 1
    for i, s in enumerate(sig):
        if s not in (0.0, 1.0):
            raise ValueError(f"signature entries must be 0 or 1, got {s}")
        out = out * (delta[i] if s == 1.0 else 1 - delta[i])
    return out


def selector(delta, signatures: Sequence[Sequence[int]]):
    """Selector K_q(delta) of eq. 3.5 / 5.4: 1 if delta is any of the location's signatures."""
    if len(signatures) == 0:
        raise ValueError("a location needs at least one signature")
    return sum(signature_indicator(delta, s) for s in signatures)


def pwa_matrix(matrices: Sequence, delta, locations: Sequence[Sequence[Sequence[int]]]):
    """Closed-form matrix M_k = sum_q M_q K_q(delta_k) (eq. 5.3).

    Parameters
    ----------
    matrices : sequence of array_like or casadi expressions
        One matrix per location q.
    locations : sequence of signature lists
        ``locations[q]`` is Delta*_q, the signatures that belong to location q.
    """
    if len(matrices) != len(locations):
        raise ValueError(f"{len(matrices)} matrices for {len(locations)} locations")
    return sum(_casadi(m) * selector(delta, sigs) for m, sigs in zip(matrices, locations))


def _casadi(m):
    return m if isinstance(m, ca.SX | ca.MX | ca.DM) else ca.DM(np.asarray(m, dtype=float))


def closed_form(pieces: Sequence[Callable], P, beta, locations: Sequence[Sequence[Sequence[int]]],
                switching_argument: Callable):
    """Closed form of a piecewise-defined map (Thm 3.1, eq. 3.6).

    Parameters
    ----------
    pieces : sequence of callables
        ``pieces[q](*args)`` is f_q (or h_q) of region q, returning a CasADi expression.
    P, beta : array_like
        Hyperplanes of eq. 3.3 (see :func:`logical_state`).
    locations : sequence of signature lists
        ``locations[q]`` lists the logical-state signatures of region q (Remark 3.2: several
        signatures may share one region).
    switching_argument : callable
        ``switching_argument(*args)`` returns the column z that the hyperplanes act on.

    Returns
    -------
    callable
        ``f(*args) = sum_q f_q(*args) K_q(H(P z - beta))``.
    """
    if len(pieces) != len(locations):
        raise ValueError(f"{len(pieces)} pieces for {len(locations)} locations")

    def f(*args):
        delta = logical_state(P, beta, switching_argument(*args))
        return sum(piece(*args) * selector(delta, sigs) for piece, sigs in zip(pieces, locations))

    return f
