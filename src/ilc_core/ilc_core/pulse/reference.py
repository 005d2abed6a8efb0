"""The reference y_ref: given samples or the documented surrogate, realised as H_ref = (A_R, B_R, C_R).

The paper's y_ref (designed in its ref. [7]) is not available. The default is "surrogate C" of the
extraction (4.2): the nominal channel's response to a 20 V, 8 us trapezoid, kept for 12 us and then
windowed by exp(-(k - k_j)/tau) so that its residual oscillation decays fast; parameters in
sim_plants/inkjet/params.yaml (surrogate_reference). Samples are realised by ERA (era.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilc_core.pulse.era import era
from ilc_core.pulse.h2 import h2_norm_sq, spectral_radius


class ReferenceError(ValueError):
    """The reference cannot be realised (too short, unstable realisation, rank deficient)."""


@dataclass(frozen=True)
class Reference:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    samples: np.ndarray     # the y_ref samples that were realised [m/s]
    fit_error: float        # relative L2 error of the realisation over the samples
    norm_sq: float          # ||H_ref||_2^2 of the realisation [(m/s)^2]
    surrogate: bool


def trapezoid(recipe: dict) -> np.ndarray:
    """The standard trapezoid u_std [V] of the surrogate recipe."""
    dwell = [float(recipe["dwell_voltage"])] * int(recipe["dwell_samples"])
    return np.array([*recipe["ramp_up"], *dwell, *recipe["ramp_down"]], dtype=float)


def filter_from_rest(numerator, denominator, u) -> np.ndarray:
    """y = (numerator(q) / denominator(q)) u from rest, descending powers of q (a shorter numerator is padded
    on the left), denominator monic: the difference equation
    y(k) = sum_j b_j u(k-j) - sum_(j>=1) a_j y(k-j), as scipy.signal.lfilter (whose import, 0.8 s, would be
    most of the time of the requests that need no SDP)."""
    den = np.asarray(denominator, dtype=float)
    m = den.size
    num = np.concatenate([np.zeros(m - np.size(numerator)), np.asarray(numerator, dtype=float)])
    u = np.asarray(u, dtype=float)
    u_pad, y_pad = np.concatenate([np.zeros(m - 1), u]), np.zeros(u.size + m - 1)
    for k in range(u.size):
        y_pad[k + m - 1] = num @ u_pad[k:k + m][::-1] - den[1:] @ y_pad[k:k + m - 1][::-1]
    return y_pad[m - 1:]


def surrogate_samples(numerator, denominator, recipe: dict) -> np.ndarray:
    """y_ref of the surrogate: y_std = H u_std over ``horizon`` samples, windowed after k_j."""
    horizon = int(recipe["horizon"])
    u = np.zeros(horizon)
    u_std = trapezoid(recipe)
    u[: u_std.size] = u_std
    y = filter_from_rest(numerator, denominator, u)
    k = np.arange(horizon)
    k_j, tau = int(recipe["window_start"]), float(recipe["window_tau"])
    return np.where(k < k_j, y, y * np.exp(-(k - k_j) / tau))


def realise(samples, order: int, hankel_size: int | None = None, surrogate: bool = False) -> Reference:
    """ERA realisation of ``samples``; ReferenceError if it is not Schur stable."""
    samples = np.asarray(samples, dtype=float)
    try:
        r = era(samples, order, hankel_size)
    except ValueError as exc:
        raise ReferenceError(str(exc)) from None
    radius = spectral_radius(r.A)
    if radius >= 1.0:
        raise ReferenceError(f"the order-{order} realisation of the reference is not Schur stable "
                             f"(pole modulus {radius:.6f}); change reference_order or the samples")
    return Reference(r.A, r.B, r.C, samples, r.fit_error, h2_norm_sq(r.A, r.B, r.C), surrogate)
