"""Surrogate reference of the printhead (the dissertation's Fig. 5.4 gives no formula).

Rest, a minimum-jerk move out by ``stroke``, a dwell, a minimum-jerk move back, rest; the
leading and trailing rests give the stable inverse room for pre- and post-actuation
(§5.3.2: about the settling time) and make the affine terms vanish at the trial ends
(A5.8). All parameters are in params.yaml (``reference``).
"""

from __future__ import annotations

import numpy as np


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """10 s^3 - 15 s^4 + 6 s^5 on s clipped to [0, 1]: rest-to-rest with zero velocity and acceleration."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def rest_to_rest(n_samples: int, sample_time: float, lead: float, move: float, dwell: float,
                 stroke: float) -> np.ndarray:
    """Out-and-back reference [m] of ``n_samples`` samples at ``sample_time`` [s].

    Parameters
    ----------
    lead, move, dwell : float
        Durations [s] of the leading rest, of each move and of the hold at the far end.
    stroke : float
        Travel [m]; must fit the 0.3 m rail.
    """
    if not 0 < stroke <= 0.3:
        raise ValueError(f"stroke {stroke} m does not fit the 0.3 m rail")
    t = np.arange(n_samples) * sample_time
    end = lead + 2 * move + dwell
    if end >= t[-1]:
        raise ValueError(f"reference timing needs {end} s but the trial lasts {t[-1]} s")
    out = minimum_jerk((t - lead) / move)
    back = minimum_jerk((t - lead - move - dwell) / move)
    return stroke * (out - back)


def default_reference(params: dict, sample_time: float) -> np.ndarray:
    """The documented surrogate at the truth rate (1999 samples at 1 ms)."""
    p = params["reference"]
    return rest_to_rest(int(p["n_samples"]), sample_time, float(p["lead"]), float(p["move"]),
                        float(p["dwell"]), float(p["stroke"]))
