"""Random relative model error of a parameter vector (Spiegel eq. 3.24-3.25 and 4.58).

theta = (1 + e) theta_hat element-wise, with e drawn uniformly in direction (a normalised
Gaussian) and of a given 2-norm; the source only says "uniform" (extraction A12).
"""

from __future__ import annotations

import numpy as np


def relative_error(norm: float, size: int, rng: np.random.Generator) -> np.ndarray:
    """A vector e with ||e||_2 = norm and a uniformly random direction.

    Raises ValueError for a negative norm or one that could flip a parameter's sign
    (|e_i| <= norm, so norm < 1 is required).
    """
    norm = float(norm)
    if not 0.0 <= norm < 1.0:
        raise ValueError(f"relative model error must be in [0, 1), got {norm}")
    d = rng.standard_normal(size)
    return norm * d / np.linalg.norm(d)
