"""Bandwidth adaptation of the time-varying Q (Bristow eq. 13-15).

Order of one adaptation step (paper, Sec. II): t-f distribution, bounding function F, STEN S;
then the bandwidth update (15); then the new Q from (9)/(11) (done by the caller).

Choices where the paper is silent (extraction §3.4, §6):
* first update: Omega_1 = L[Omega_0 + F_0 S_0 / max S_0] (exploratory increase);
* sgn(0) := ``sign_at_zero`` (default -1, "explore upward"); 0 keeps the literal sign;
* L(q): zero-phase Gaussian smoother along k with standard deviation ``smoothing_time`` [s];
* after L(q) the profile is clipped to [Omega_min, Omega_max] (Assumption 2 needs Omega >= 0).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d


def short_time_error_norm(e, half_width: int) -> np.ndarray:
    """S(k) = 1/(2 N_S) sum_{tau=-N_S}^{N_S} e(k - tau)^2, zero outside the trial (eq. 14, literal 1/(2 N_S))."""
    if half_width < 1:
        raise ValueError(f"STEN half-width N_S must be >= 1 sample, got {half_width}")
    e2 = np.square(np.asarray(e, dtype=np.float64))
    return np.convolve(e2, np.ones(2 * half_width + 1), mode="same") / (2 * half_width)


def smooth(profile, sigma_samples: float) -> np.ndarray:
    """L(q): zero-phase Gaussian smoothing along k (edges held by nearest-value extension)."""
    profile = np.asarray(profile, dtype=np.float64)
    return profile.copy() if sigma_samples <= 0 else gaussian_filter1d(profile, sigma_samples, mode="nearest")


def update_bandwidth(omega, omega_prev, sten, sten_prev, bound, *, first: bool, sigma_samples: float,
                     omega_min: float, omega_max: float, sign_at_zero: float = -1.0) -> tuple[np.ndarray, np.ndarray]:
    """One step of eq. (15) (typo F_i(i) read as F_i(k)).

    Parameters
    ----------
    omega, omega_prev : ndarray
        Omega_i(k) and Omega_{i-1}(k) [rad/s].
    sten, sten_prev : ndarray
        S_i(k), S_{i-1}(k) (units of e^2); ``sten_prev`` is ignored when ``first``.
    bound : ndarray
        F_i(k) [rad/s].
    first : bool
        First update: step upward everywhere (no Omega_{i-1}, S_{i-1} yet).
    sigma_samples : float
        Standard deviation of L(q) in samples.
    omega_min, omega_max : float
        Clipping range [rad/s].
    sign_at_zero : float
        Value used for sgn(0) in (15): -1 raises Omega where nothing changed, 0 is literal.

    Returns
    -------
    (omega_next, sign) : the new profile and the sgn term used (for diagnostics).
    """
    omega = np.asarray(omega, dtype=np.float64)
    scale = np.max(sten)
    step = bound * (sten / scale if scale > 0 else np.zeros_like(sten))
    if first:
        sign = -np.ones_like(omega)
    else:
        sign = np.sign((omega - omega_prev) * (sten - sten_prev))
        sign[sign == 0] = sign_at_zero
    raw = omega - sign * step  # eq. (15) before L(q)
    return np.clip(smooth(raw, sigma_samples), omega_min, omega_max), sign
