"""PWA model of the deposited droplet volume (Spiegel Sec. 2.3, eq. 2.49-2.58).

Discrete time, T_s = 50 us, time-switched locations: approach (t < t_c), contiguity
(t_c <= t < t_r) and retraction (t >= t_r), with the reset (2.53) on the first contiguity
step (half-open intervals as in eq. 2.54, errata A8). The step is written in closed form with
the Heaviside selectors of ilc_core.hybrid on the time t (hyperplanes t = t_c, t = t_c + T_s,
t = t_r; Thm 3.1), so it can be lifted and differentiated like any other closed-form model.

State [Q(t), Q(t+T_s), V(t), V_d(t)]: flow [m^3/s], total volume outside the nozzle and
droplet volume [m^3]. Input u(t) = V(t)^2 - V_l^2 [V^2] (eq. 2.57).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ilc_core.hybrid import closed_form

# signatures of delta = H([t - t_c, t - t_c - T_s, t - t_r]) per stage
STAGES = ("approach", "first contiguity", "contiguity", "retraction")
_SIGNATURES = ([[0, 0, 0]], [[1, 0, 0]], [[1, 1, 0]], [[1, 1, 1], [1, 0, 1], [0, 0, 1], [0, 1, 1]])


@dataclass(frozen=True)
class PwaDropletParams:
    """Parameters of eq. 2.51-2.58 (identified per experiment; none are reported).

    approach, contiguity : (a_1, a_2, b) of Q(t+2T) = a_1 Q(t+T) + a_2 Q(t) + b u(t) (2.56, 2.58):
        tilde parameters (approach and retraction) and bar parameters (contiguity).
    """

    sample_time: float
    t_c: float
    t_r: float
    approach: tuple
    contiguity: tuple
    b_Qd: float
    psi0: float
    psi1: float
    volume0: float = 0.0

    def __post_init__(self):
        if not self.t_r >= self.t_c + self.sample_time:
            raise ValueError("retraction must start at least one sample after contiguity (t_r >= t_c + T_s)")


def step_function(p: PwaDropletParams) -> ca.Function:
    """(x[4], u, t) -> x_next: one step of f_Q (2.58) cascaded with f_Vd (2.54) in closed form."""
    x, u, t = ca.SX.sym("x", 4), ca.SX.sym("u"), ca.SX.sym("t")
    T = p.sample_time
    Q0, Q1, V, Vd = x[0], x[1], x[2], x[3]
    vol = 0.5 * T * (Q1 + Q0)  # (2.55)

    def flow(coef):
        a1, a2, b = coef
        return a1 * Q1 + a2 * Q0 + b * u  # (2.56)

    approach = ca.vertcat(Q1, flow(p.approach), V + vol, Vd)
    first = ca.vertcat(Q1, flow(p.contiguity), V + vol, p.psi0 * V + Vd + p.b_Qd * vol + p.psi1)  # reset (2.53)
    contiguity = ca.vertcat(Q1, flow(p.contiguity), V + vol, Vd + p.b_Qd * vol)  # (2.52)
    f = closed_form([lambda *a: approach, lambda *a: first, lambda *a: contiguity, lambda *a: approach],
                    np.eye(3), [p.t_c, p.t_c + T, p.t_r], _SIGNATURES, lambda *a: ca.vertcat(t, t, t))
    return ca.Function("pwa_droplet_step", [x, u, t], [f(x, u, t)])


def simulate(p: PwaDropletParams, u) -> dict:
    """Q, V and V_d at t = k T_s, k = 0..n-1, for the input u(0..n-1); Q(0) = Q(T) = 0."""
    u = np.asarray(u, dtype=np.float64)
    n = u.size
    step = step_function(p).mapaccum("pwa", n - 1)
    t = np.arange(n - 1) * p.sample_time
    X = np.asarray(step(np.array([0.0, 0.0, p.volume0, 0.0]), u[None, : n - 1], t[None, :]))
    X = np.hstack([np.array([[0.0], [0.0], [p.volume0], [0.0]]), X])
    return {"t": np.arange(n) * p.sample_time, "Q": X[0], "volume": X[2], "droplet": X[3]}


def droplet_from_flow(p: PwaDropletParams, Q, volume0: float | None = None) -> np.ndarray:
    """V_d driven by a given (e.g. measured) flow Q through f_Vd alone (eq. 2.54)."""
    Q = np.asarray(Q, dtype=np.float64)
    T = p.sample_time
    V, Vd = (p.volume0 if volume0 is None else volume0), 0.0
    out = np.zeros(Q.size)
    for k in range(Q.size - 1):
        t, vol = k * T, 0.5 * T * (Q[k + 1] + Q[k])
        if p.t_c <= t < p.t_c + T:
            Vd = p.psi0 * V + Vd + p.b_Qd * vol + p.psi1
        elif p.t_c + T <= t < p.t_r:
            Vd = Vd + p.b_Qd * vol
        V = V + vol
        out[k + 1] = Vd
    return out
