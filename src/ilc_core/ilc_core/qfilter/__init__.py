"""Time-varying Q-filters for ILC and their adaptation (Bristow & Alleyne, eq. 9-15, Theorems 1-3).

* ``gaussian``: the banded time-varying Gaussian Q (eq. 9, 11), causal or non-causal, O(N M) products.
* ``wvd``: Wigner-Ville distribution (12), literal or pseudo (lag window), and the bounding function (13).
* ``adaptation``: short-time error norm (14) and the bandwidth update (15) with smoothing and clipping.
* ``certificates``: eigenvalue check (7, 10), Lyapunov gamma/kappa (23-29), dwell bound (Theorem 3, 33),
  direct ||A^n||_2 on the realised switching sequence.

Units: Omega and F in rad/s, T in s, W and S in (error unit)^2.
"""

from ilc_core.qfilter.gaussian import TimeVaryingQ, default_width, gaussian_taps, validate_bandwidth

__all__ = ["TimeVaryingQ", "default_width", "gaussian_taps", "validate_bandwidth"]
