"""Rate conversion between the 1 ms truth loop and the 2 ms control model (Spiegel §5.4.1).

Outputs are downsampled (samples 0, 2, ..., extraction A31: plain downsampling, the ILC
law's Q filter already low-passes); inputs are upsampled with a zero-order hold and
truncated to the truth length (A30).
"""

import numpy as np


def downsample(signal, ratio: int) -> np.ndarray:
    """Every ``ratio``-th sample, starting with the first: 1999 -> 1000 samples for ratio 2."""
    return np.asarray(signal, dtype=np.float64)[::ratio].copy()


def zoh_upsample(signal, ratio: int, n_fast: int) -> np.ndarray:
    """Hold each sample for ``ratio`` fast samples, truncated to ``n_fast`` samples."""
    fast = np.repeat(np.asarray(signal, dtype=np.float64), ratio)
    if fast.size < n_fast:
        raise ValueError(f"{np.size(signal)} slow samples cover only {fast.size} of {n_fast} fast samples")
    return fast[:n_fast]
