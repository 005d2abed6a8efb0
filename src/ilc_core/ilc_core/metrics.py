"""Error metrics of one trial; the one place where they are defined.

e = r - y. NRMSE = RMS(e) / ||r||_inf, the normalisation of Spiegel eq. (4.59) and (5.86)
(Table 5.2, the Ch. 3 "amplitude of r" convention); for a zero reference the plain RMS is
returned. Peak error = max |e|.
"""

import numpy as np


def rms(x) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def max_abs(x) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.max(np.abs(x))) if x.size else 0.0


def nrmse(reference, output) -> float:
    """RMS(r - y) / max|r| (Spiegel 4.59 / 5.86)."""
    r = np.asarray(reference, dtype=np.float64)
    e = r - np.asarray(output, dtype=np.float64)
    scale = max_abs(r)
    return rms(e) / scale if scale > 0 else rms(e)


def trial_metrics(reference, output) -> dict:
    """{'nrmse', 'rms', 'max_abs'} of the error r - y of one trial."""
    e = np.asarray(reference, dtype=np.float64) - np.asarray(output, dtype=np.float64)
    return {"nrmse": nrmse(reference, output), "rms": rms(e), "max_abs": max_abs(e)}
