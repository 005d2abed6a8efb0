"""Error metrics of one trial; the one place where they are defined.

e = r - y. NRMSE = RMS(e) / RMS(r) (normalised by the reference's RMS, as Spiegel's
Table 5.2 uses it); for a zero reference the plain RMS is returned.
"""

import numpy as np


def rms(x) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def max_abs(x) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.max(np.abs(x))) if x.size else 0.0


def nrmse(reference, output) -> float:
    r = np.asarray(reference, dtype=np.float64)
    e = r - np.asarray(output, dtype=np.float64)
    scale = rms(r)
    return rms(e) / scale if scale > 0 else rms(e)


def trial_metrics(reference, output) -> dict:
    """{'nrmse', 'rms', 'max_abs'} of the error r - y of one trial."""
    e = np.asarray(reference, dtype=np.float64) - np.asarray(output, dtype=np.float64)
    return {"nrmse": nrmse(reference, output), "rms": rms(e), "max_abs": max_abs(e)}
