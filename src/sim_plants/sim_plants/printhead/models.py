"""Truth and control models of the printhead positioning loop (Spiegel §5.4.1, Table 5.1).

Plant: a discrete LTI motor-to-position model from its zeros, poles and zpk gain (A29).
Feedback: low-pass filter (5.64) in series with a PD controller (5.65) whose proportional
gain switches on the previous error (5.66), realised with the error-memory state of
(5.67)-(5.69); C^C is padded to 1x3 with a trailing 0 (A27).

* ``control_model`` is the monolithic PWA closed loop (5.70)-(5.75) at 2 ms, input the
  feedforward u, output the position, affine term F_k driven by the reference.
* ``TruthLoop`` simulates the 1 ms truth closed loop with process noise at the plant input,
  the encoder grid and measurement noise at its output; the controller sees the measured
  (noisy) position (A33). Its one step is the CasADi function :func:`truth_step`, run over
  the trial as compiled C (or in CasADi's virtual machine without a compiler).
"""

from __future__ import annotations

import functools
import pathlib
from dataclasses import dataclass

import casadi as ca
import numpy as np
import yaml
from scipy.signal import zpk2ss

from ilc_core.inversion.pwa import PWAModel
from sim_plants.stepper import StepLoop

PARAMS = yaml.safe_load(pathlib.Path(__file__).with_name("params.yaml").read_text())


@dataclass(frozen=True)
class Plant:
    """Discrete LTI plant x+ = A x + B c, y = C x (strictly proper), sample time ``ts`` [s]."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    ts: float


def plant(column: dict, zeros_key: str = "zeros") -> Plant:
    """The Table 5.1 plant of one model column ('truth' or 'control' parameters)."""
    poles = np.array([complex(re, im) for re, im in column["poles"]])
    A, B, C, D = zpk2ss(np.array(column[zeros_key], dtype=float), poles, float(column["gain"]))
    if np.any(np.abs(D) > 0):
        raise ValueError("printhead plant must be strictly proper")
    return Plant(np.real(A), np.real(B).ravel(), np.real(C).ravel(), float(column["sample_time"]))


@dataclass(frozen=True)
class Controller:
    """Switched PD + low-pass feedback (5.67)-(5.69) in both gain locations."""

    A: np.ndarray        # (3, 3)
    B: np.ndarray        # (3,)
    C: np.ndarray        # (2, 3): row q is C^C with K_p of location q (1x3, trailing 0, A27)
    D: np.ndarray        # (2,):  D^C of each location
    e_switch: float      # [m]

    def location(self, e_prev: float) -> int:
        """0 (K_p,1) when |e_{k-1}| <= e_switch, else 1 (K_p,2), eq. 5.66."""
        return 0 if abs(e_prev) <= self.e_switch else 1


def controller(column: dict, gains: dict | None = None) -> Controller:
    """Feedback controller of one model column at that column's sample time."""
    g = PARAMS["controller"] if gains is None else gains
    lp, ts, kd = column["lowpass"], float(column["sample_time"]), float(g["kd"])
    a1, a2, b = float(lp["a1"]), float(lp["a2"]), float(lp["b"])
    A = np.array([[0.0, 1.0, 0.0], [-a2, -a1, 0.0], [0.0, 0.0, 0.0]])        # (5.67)
    B = np.array([0.0, 1.0, 1.0])
    rows, feed = [], []
    for kp in (float(g["kp_low"]), float(g["kp_high"])):
        rows.append(-b * np.array([kd * (1 + a2) / ts + kp * a2, kd * a1 / ts + kp * (a1 - 1), 0.0]))   # (5.68)
        feed.append(b * (kp + kd / ts))                                                          # (5.69)
    return Controller(A, B, np.array(rows), np.array(feed), float(g["e_switch"]))


def control_model(reference: np.ndarray, zeros: str = "zeros") -> PWAModel:
    """Monolithic PWA control model (5.70)-(5.75) for one control-rate reference r(0..K).

    ``zeros='zeros_as_printed'`` selects the printed +33.10 zero (unstable loop, A26).
    The model has K = len(reference) - 1 steps; F_k uses r_k, k = 0..K-1.
    """
    col = PARAMS["control"]
    p, c = plant(col, zeros), controller(col)
    npl = p.A.shape[0]
    A, B, F = [], [], []
    r = np.asarray(reference, dtype=float)[:-1]
    for q in range(2):
        A.append(np.block([[p.A - c.D[q] * np.outer(p.B, p.C), np.outer(p.B, c.C[q])],
                           [-np.outer(c.B, p.C), c.A]]))                        # (5.72)
        B.append(np.r_[p.B, np.zeros(3)])
        F.append(np.outer(r, np.r_[p.B * c.D[q], c.B]))
    n = npl + 3
    sel = np.zeros(n)
    sel[-1] = 1.0
    e = c.e_switch
    return PWAModel(A=np.array(A), B=np.array(B), C=np.r_[p.C, np.zeros(3)], F=np.array(F),
                    P=np.array([-sel, sel]), beta=np.array([-e, -e]),                  # (5.74)
                    signatures=(((1, 1),), ((1, 0), (0, 1))))                         # (5.75)


def _round_half_even(x):
    """x rounded to the nearest whole number, ties to even (Python's round), for CasADi symbols."""
    f = ca.floor(x)
    d = x - f                                   # exact: f is the whole part of x
    return f + ca.if_else(d > 0.5, 1.0, ca.if_else(d == 0.5, ca.fabs(ca.fmod(f, 2.0)), 0.0))


@functools.cache
def truth_step(n_plant: int) -> ca.Function:
    """One truth-rate step of the closed loop (x, w, theta) -> (x_next, [y, y_meas]).

    x = [plant state (n_plant), controller state (3)]; w = [r_k, u_k + w_c,k, w_y,k] (reference [m],
    feedforward plus process noise [V], measurement noise [m]); theta = :meth:`TruthLoop.theta`.
    The position is rounded to the encoder grid (resolution 0: no encoder), the measurement noise added, and
    the controller (5.67)-(5.69) in the location of its error memory (5.66) sees the measured position (A33).
    """
    x, w = ca.SX.sym("x", n_plant + 3), ca.SX.sym("w", 3)
    th = ca.SX.sym("theta", n_plant * n_plant + 2 * n_plant + 9 + 3 + 6 + 2 + 2)
    Ap, Bp, Cp, Ac, Bc, Cc, Dc, e_switch, res = _unpack(th, n_plant)
    xp, xc = x[:n_plant], x[n_plant:]
    y = ca.mtimes(Cp, xp)
    y_meas = ca.if_else(res > 0, res * _round_half_even(y / res), y) + w[2]
    e = w[0] - y_meas
    high = ca.fabs(xc[2]) > e_switch                                              # location 2, (5.66)
    cmd = ca.if_else(high, ca.mtimes(Cc[1, :], xc) + Dc[1] * e, ca.mtimes(Cc[0, :], xc) + Dc[0] * e) + w[1]
    x_next = ca.vertcat(ca.mtimes(Ap, xp) + Bp * cmd, ca.mtimes(Ac, xc) + Bc * e)   # plant; (5.67)
    return ca.Function("printhead_truth_step", [x, w, th], [x_next, ca.vertcat(y, y_meas)])


def _unpack(theta, n: int):
    """The blocks of theta: A_p (n x n), B_p, C_p, A_C (3 x 3), B_C, C_C (2 x 3), D_C (2), e_switch, resolution."""
    sizes = [(n, n), (n, 1), (1, n), (3, 3), (3, 1), (2, 3), (2, 1)]
    out, at = [], 0
    for rows, cols in sizes:
        out.append(ca.reshape(theta[at:at + rows * cols], rows, cols))
        at += rows * cols
    return (*out, theta[at], theta[at + 1])


@functools.cache
def _truth_loop(n_plant: int, backend: str) -> StepLoop:
    return StepLoop(truth_step(n_plant), backend)


class TruthLoop:
    """The 1 ms truth closed loop (Table 5.1 truth column) with noise and encoder.

    Parameters
    ----------
    noise : bool
        Draw process and measurement noise (sigma from params.yaml); False for a noise-free run.
    encoder : bool
        Round the position to the encoder grid before the measurement noise is added.
    gain_scale : float
        Factor on the truth plant gain (``--model-error`` E gives 1 + E; 1 is Table 5.1).
    backend : {"auto", "compiled", "vm"}
        How :func:`truth_step` runs over a trial (:class:`sim_plants.stepper.StepLoop`).
    """

    def __init__(self, noise: bool = True, encoder: bool = True, gain_scale: float = 1.0, backend: str = "auto"):
        col = dict(PARAMS["truth"], gain=float(PARAMS["truth"]["gain"]) * gain_scale)
        self.plant, self.ctrl = plant(col), controller(col)
        nz = PARAMS["noise"]
        self.process_std = float(nz["process_std"]) if noise else 0.0
        self.measurement_std = float(nz["measurement_std"]) if noise else 0.0
        self.resolution = float(nz["encoder_resolution"]) if encoder else 0.0
        self.stepper = _truth_loop(self.plant.B.size, backend)

    @property
    def theta(self) -> np.ndarray:
        """Parameters of :func:`truth_step`: matrices column-major (CasADi's order), e_switch [m], resolution [m]."""
        p, c = self.plant, self.ctrl
        blocks = (p.A, p.B, p.C, c.A, c.B, c.C, c.D, [c.e_switch, self.resolution])
        return np.concatenate([np.ravel(b, order="F") for b in blocks])

    def simulate(self, reference: np.ndarray, u: np.ndarray, rng: np.random.Generator | None):
        """True and measured positions [m] for reference r and feedforward u [V] at 1 ms.

        The noise is drawn from ``rng`` as two blocks (process, then measurement) of
        len(u) samples each, so a seeded generator reproduces a trial exactly.
        """
        n = u.size
        w_c = self.process_std * rng.standard_normal(n) if self.process_std else np.zeros(n)
        w_y = self.measurement_std * rng.standard_normal(n) if self.measurement_std else np.zeros(n)
        W = np.column_stack([np.asarray(reference, dtype=float), u + w_c, w_y])
        Y = self.stepper.run(np.zeros(self.plant.B.size + 3), W, self.theta)
        return Y[:, 0].copy(), Y[:, 1].copy()
