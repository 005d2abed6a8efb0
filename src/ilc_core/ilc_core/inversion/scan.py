"""The switched linear recursion x_{k+1} = A_{q_k} x_k + g_k as one compiled C loop.

The PWA model's linearisation and the PWA stable inverse (Spiegel eq. 5.59-5.61, 4.13-4.18)
are this recursion along a known location sequence q. ``switched_scan`` runs it in a fixed
20-line C function (the matrices, the sequence and the forcing are data, so one library serves
every model, trial length and location sequence), built once per machine with the system C
compiler into the learner/ folder of the ilc-ros cache and loaded with ctypes. It returns None
where no compiler works (ILC_COMPILE=0, none found, build failure): callers then use the blocked
numpy recursion ``lti_scan`` run by run, which computes the same states to rounding.
"""

from __future__ import annotations

import ctypes
import subprocess

import numpy as np

from ilc_core.nonlinear.compiled import cached_library, compiler, learner_cache_dir

_SOURCE = """
/* x[k+1] = A[q[k]] x[k] + g[k], k = 0..K-1; A (Q, n, n), x (K+1, n, m), g (K, n, m), all row-major. */
void ilc_switched_scan(const double* A, const long long* q, const double* g, double* x,
                       long long n, long long m, long long K) {
  long long k, a, b, j;
  for (k = 0; k < K; ++k) {
    const double* Ak = A + q[k] * n * n;
    const double* xk = x + k * n * m;
    const double* gk = g + k * n * m;
    double* xn = x + (k + 1) * n * m;
    for (a = 0; a < n; ++a)
      for (j = 0; j < m; ++j) {
        double s = 0.0;
        for (b = 0; b < n; ++b) s += Ak[a * n + b] * xk[b * m + j];
        xn[a * m + j] = s + gk[a * m + j];
      }
  }
}
"""
_LIBRARIES: dict = {}  # compiler path -> loaded C function, or None where building it failed


def _kernel():
    """The loaded C function, or None where it cannot be built (tried once per compiler and process)."""
    cc = compiler()
    if cc is None:
        return None
    if cc not in _LIBRARIES:
        _LIBRARIES[cc] = _load()
    return _LIBRARIES[cc]


def _load():
    try:
        fn = ctypes.CDLL(str(cached_library(learner_cache_dir(), "switched_scan", _SOURCE))).ilc_switched_scan
    except (OSError, RuntimeError, subprocess.SubprocessError):
        return None
    dbl = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    out = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS,WRITEABLE")
    idx = np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")
    fn.argtypes = [dbl, idx, dbl, out, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong]
    fn.restype = None
    return fn


def switched_scan(A: np.ndarray, q: np.ndarray, g: np.ndarray, x0) -> np.ndarray | None:
    """States x_0..x_K (K+1, n[, m]) of x_{k+1} = A[q_k] x_k + g_k, or None without a compiled kernel.

    Parameters
    ----------
    A : array (Q, n, n)
        One matrix per location.
    q : int array (K,)
        Location of each step, 0 <= q_k < Q (not checked: the callers' sequences are valid).
    g : array (K, n) or (K, n, m)
        Forcing of each step (m right-hand sides at once).
    x0 : array (n,) or (n, m), or None for zero
    """
    fn = _kernel()
    if fn is None:
        return None
    g = np.ascontiguousarray(g, dtype=np.float64)
    K, n = g.shape[0], g.shape[1]
    m = g.shape[2] if g.ndim == 3 else 1
    x = np.empty((K + 1,) + g.shape[1:])
    x[0] = 0.0 if x0 is None else x0
    fn(np.ascontiguousarray(A, dtype=np.float64), np.ascontiguousarray(q, dtype=np.int64), g, x, n, m, K)
    return x
