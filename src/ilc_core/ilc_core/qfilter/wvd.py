"""Discrete Wigner-Ville distribution of a real trial signal (Bristow eq. 12) and the bounding function (13).

W(k, theta) = (1/pi) sum_{tau=-L}^{L} e(k - tau) e(k + tau) exp(-j 2 theta tau)
            = (1/pi) [ r_k(0) + 2 sum_{tau>=1} h(tau) r_k(tau) cos(2 theta tau) ],   r_k(tau) = e(k-tau) e(k+tau),

evaluated with one real FFT per row on theta_m = pi m / K rad/sample, m = 0..K/2, i.e. the
unaliased band [0, pi/2] rad/sample = [0, pi/(2T)] rad/s (extraction §3.1). Samples outside the
trial are zero.

* literal (default): L = N - 1, h = 1; with zero padding the effective half-width is min(k, N-1-k).
  Cost O(N^2 log N) time, computed in row chunks so memory stays O(chunk * N).
* pseudo-WVD: a fixed lag half-width L_w with a Hann lag window h(tau) = 0.5 (1 + cos(pi tau / (L_w + 1)));
  cost O(N L_w log L_w), memory O(N L_w) at most.

Rows are produced chunk by chunk; the full N x K array is never stored by ``bounding_function``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.fft import next_fast_len, rfft

_CHUNK_ELEMENTS = 500_000  # rows * lags per chunk: about 16 MB of FFT output whatever N


def lag_half_width(n_samples: int, pseudo_half_width: int | None) -> int:
    """L: (N-1)//2 for the literal distribution (larger lags only meet zero padding), else L_w."""
    literal = max((n_samples - 1) // 2, 0)
    return literal if pseudo_half_width is None else min(int(pseudo_half_width), literal)


def fft_length(half_width: int) -> int:
    """K >= 2 (L + 1): the grid step pi/K rad/sample over-samples the lag resolution twice."""
    return next_fast_len(2 * (half_width + 1))


def frequency_grid(half_width: int, sample_time: float) -> np.ndarray:
    """omega_m = pi m / (K T) rad/s, m = 0..K/2 (the rows' frequency axis)."""
    k = fft_length(half_width)
    return math.pi * np.arange(k // 2 + 1) / (k * sample_time)


def wvd_chunks(e, pseudo_half_width: int | None = None) -> Iterator[tuple[slice, np.ndarray]]:
    """Yield (rows, W[rows, m]) chunk by chunk; W in units of e^2 on ``frequency_grid``."""
    e = np.asarray(e, dtype=np.float64)
    n = e.size
    half = lag_half_width(n, pseudo_half_width)
    k_fft = fft_length(half)
    lag_weight = np.full(half + 1, 2.0)
    lag_weight[0] = 1.0
    if pseudo_half_width is not None:
        lag_weight *= 0.5 * (1.0 + np.cos(np.pi * np.arange(half + 1) / (half + 1)))
    windows = sliding_window_view(np.pad(e, half), 2 * half + 1)  # windows[k, j] = e(k + j - half)
    rows = max(1, _CHUNK_ELEMENTS // (half + 1))
    for k0 in range(0, n, rows):
        win = windows[k0 : k0 + rows]
        lag_products = win[:, half::-1] * win[:, half:]  # r_k(tau), tau = 0..half
        yield slice(k0, k0 + win.shape[0]), rfft(lag_products * lag_weight, n=k_fft, axis=1).real / math.pi


def wigner_ville(e, pseudo_half_width: int | None = None) -> np.ndarray:
    """The whole distribution W (N x (K/2+1)); for small N and tests only (O(N^2) memory when literal)."""
    return np.concatenate([w for _, w in wvd_chunks(e, pseudo_half_width)], axis=0)


def max_distribution(e, pseudo_half_width: int | None = None) -> float:
    """max_{k, omega} W(k, omega) (used to set the level c as a fraction of it)."""
    return max(float(w.max()) for _, w in wvd_chunks(e, pseudo_half_width))


def bounding_rows(w: np.ndarray, level: float, omega_grid: np.ndarray) -> np.ndarray:
    """F(k) of eq. (13) for rows of W on ``omega_grid`` [rad/s].

    On a grid W = c never holds exactly, so (extraction §3.2): F = the highest omega with W >= c,
    refined by linear interpolation to the crossing with the next grid point; F = 0 if W < c
    everywhere; F = the band top pi/(2T) if W >= c at the top of the grid.
    """
    above = w >= level
    top = w.shape[1] - 1
    last = top - np.argmax(above[:, ::-1], axis=1)  # highest index with W >= c
    f = np.zeros(w.shape[0])
    has = above.any(axis=1)
    step = omega_grid[1] - omega_grid[0]
    inner = has & (last < top)
    rows = np.flatnonzero(inner)
    w_hi, w_next = w[rows, last[rows]], w[rows, last[rows] + 1]
    frac = (w_hi - level) / (w_hi - w_next)  # in [0, 1): w_next < c <= w_hi
    f[rows] = omega_grid[last[rows]] + frac * step
    f[has & (last == top)] = omega_grid[top]
    return f


def bounding_function(e, level: float, sample_time: float, pseudo_half_width: int | None = None) -> np.ndarray:
    """F(k) [rad/s] of eq. (13) with the level set W = c (``level`` in units of e^2), chunk by chunk."""
    e = np.asarray(e, dtype=np.float64)
    grid = frequency_grid(lag_half_width(e.size, pseudo_half_width), sample_time)
    f = np.zeros(e.size)
    for rows, w in wvd_chunks(e, pseudo_half_width):
        f[rows] = bounding_rows(w, level, grid)
    return f
