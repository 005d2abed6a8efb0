"""One mu-RD axis: surrogate nonlinear closed loop (truth) and its linear control model.

Truth, per sample k (ZOH over T, exact for the linear part, friction held over the sample):

    x'' = wn^2 (r + u - x) - 2 zeta wn x' - f(x'),
    f(v) = [a_c + (a_s - a_c) exp(-(v / v_s)^2)] sgn(v) + sigma v,   stiction |wn^2 (r+u-x)| <= a_s at v = 0,

then the unmodelled mode y_m = wn_r^2 / (s^2 + 2 zeta_r wn_r s + wn_r^2) x (Tustin, pre-warped, no added
delay), non-repeating noise, and encoder quantisation. The control model is the linear loop alone,
T_cl(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2) with ZOH (relative degree 1, extraction §6 items 3-6).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm
from scipy.signal import bilinear, cont2discrete, lfilter

from ilc_core.lifted import LiftedLTI
from sim_plants.plant import Plant


def closed_loop_tf(wn: float, zeta: float, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation (num, den in descending powers of z) of wn^2 / (s^2 + 2 zeta wn s + wn^2)."""
    num, den, _ = cont2discrete(([wn**2], [1.0, 2 * zeta * wn, wn**2]), sample_time, "zoh")
    return np.ravel(num), np.ravel(den)


def control_model(axis: dict, n_samples: int, sample_time: float) -> LiftedLTI:
    """Lifted control model of one axis (no friction, no mode, nominal wn)."""
    num, den = closed_loop_tf(2 * math.pi * axis["wn_hz"], axis["zeta"], sample_time)
    return LiftedLTI.from_transfer_function(num, den, n_samples, sample_time)


def mode_filter(mode_hz: float, mode_zeta: float, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Tustin discretisation of the unit-DC-gain mode, pre-warped at its frequency."""
    wr = 2 * math.pi * mode_hz
    warp = 2 / sample_time * math.tan(wr * sample_time / 2)
    return bilinear([warp**2], [1.0, 2 * mode_zeta * warp, warp**2], fs=1 / sample_time)


class AxisPlant(Plant):
    """Truth simulation of one axis; trial input u and output y in metres.

    Parameters
    ----------
    axis : dict
        One ``axes`` entry of params.yaml.
    reference : ndarray
        r (length N) [m]; the trial starts at rest at r(0).
    sample_time : float
        T [s].
    wn_scale : float
        Truth wn = wn_scale * nominal wn (1 + model error).
    seed : int
        Noise seed.
    """

    def __init__(self, name: str, axis: dict, reference: np.ndarray, sample_time: float,
                 wn_scale: float = 1.0, seed: int = 0):
        limit = float(axis["input_limit"])
        super().__init__(sample_time, reference.size, (-limit, limit), seed)
        self.name = name
        self.axis = axis
        self.reference = np.asarray(reference, dtype=np.float64)
        wn = 2 * math.pi * axis["wn_hz"] * wn_scale
        a = np.array([[0.0, 1.0], [-wn * wn, -2 * axis["zeta"] * wn]])
        aug = np.zeros((4, 4))
        aug[:2, :2], aug[:2, 2:] = a, np.array([[0.0, 0.0], [wn * wn, -1.0]])  # inputs: command, friction
        phi = expm(aug * sample_time)
        self._phi, self._gamma = phi[:2, :2], phi[:2, 2:]
        self._wn2, self._damp = wn * wn, 2 * axis["zeta"] * wn
        self._mode = mode_filter(axis["mode_hz"], axis["mode_zeta"], sample_time)

    def loop_position(self, command: np.ndarray) -> np.ndarray:
        """Carriage position x(k) [m] for the command r + u (the nonlinear loop with friction)."""
        (p00, p01), (p10, p11) = self._phi.tolist()
        (g0c, g0f), (g1c, g1f) = self._gamma.tolist()
        ax = self.axis
        a_c, a_s, v_s, sigma = ax["coulomb"], ax["static"], ax["stribeck_velocity"], ax["viscous"]
        wn2, damp = self._wn2, self._damp
        x, v = float(command[0]), 0.0
        out = np.empty(command.size)
        for k, w in enumerate(command.tolist()):
            out[k] = x
            drive = wn2 * (w - x) - damp * v
            if v == 0.0:
                if abs(drive) <= a_s:
                    continue  # stuck
                f = a_s if drive > 0 else -a_s
            else:
                f = (a_c + (a_s - a_c) * math.exp(-(v / v_s) ** 2)) * (1.0 if v > 0 else -1.0) + sigma * v
            x, v_new = p00 * x + p01 * v + g0c * w + g0f * f, p10 * x + p11 * v + g1c * w + g1f * f
            if v_new * (v if v != 0.0 else f) < 0.0:
                v_new = 0.0  # velocity reversal inside the sample: stick
            v = v_new
        return out

    def _simulate(self, u):
        x = self.loop_position(self.reference + u)
        b, a = self._mode
        y = x[0] + lfilter(b, a, x - x[0])  # the mode starts at rest
        y = y + self.axis["noise"] * self.rng.standard_normal(y.size)
        q = self.axis["quantum"]
        return q * np.round(y / q)
