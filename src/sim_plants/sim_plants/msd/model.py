"""Piecewise nonlinear mass-spring-damper (Spiegel Sec. 3.3): RK4 truth (3.16-3.17) and the
closed-form hybrid forward-Euler control model (3.18-3.20) for Newton ILC. The truth steps are
CasADi functions run over a trial as compiled C (sim_plants.stepper.StepLoop).

Parameters theta = [m, rho0, rho1, nu, kappa0, kappa1] (eq. 3.22), dimensionless as printed.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ilc_core.hybrid import closed_form
from sim_plants.stepper import StepLoop

THETA_NAMES = ("mass", "rho0", "rho1", "damping", "kappa0", "kappa1")


def theta_vector(d: dict) -> np.ndarray:
    return np.array([float(d[k]) for k in THETA_NAMES])


def euler_step_function(theta, Ts: float, damping_as_printed: bool = False) -> ca.Function:
    """(x, u, p) -> x(k+1) of (3.18)-(3.19), x = [y(k), y(k+1)], as one closed-form hybrid map.

    The regions are split by P = [-1 0 0], beta = 0 on [y(k), y(k+1), u(k)] (3.20):
    delta = H(-y(k)) = 1 selects kappa1 (y <= 0), delta = 0 selects kappa0 (Thm 3.1).
    """
    m, rho0, rho1, nu, k0, k1 = (float(v) for v in theta)
    x, u, p = ca.MX.sym("x", 2), ca.MX.sym("u"), ca.MX.sym("p", 0)

    def piece(kappa):
        def f(x, u):
            damp = x[1] if damping_as_printed else x[1] - x[0]  # A9: forward Euler of y'
            y2 = 2 * x[1] - x[0] + Ts**2 / m * (-kappa * x[0] ** 3 - nu / Ts * damp + rho0 * u + rho1 * ca.atan(u))
            return ca.vertcat(x[1], y2)
        return f

    f = closed_form([piece(k1), piece(k0)], P=[[-1.0, 0.0, 0.0]], beta=[0.0], locations=[[[1]], [[0]]],
                    switching_argument=lambda x, u: ca.vertcat(x, u))
    return ca.Function("msd_euler", [x, u, p], [f(x, u)])


def output_function() -> ca.Function:
    x = ca.MX.sym("x", 2)
    return ca.Function("msd_y", [x], [x[0]])


@functools.cache
def euler_truth_step(Ts: float, damping_as_printed: bool) -> ca.Function:
    """(x = [y(k), y(k+1)], w = [u(k)], theta) -> (x(k+1), y(k+2)) of the forward-Euler recursion (3.19)."""
    x, w, th = ca.SX.sym("x", 2), ca.SX.sym("w", 1), ca.SX.sym("theta", len(THETA_NAMES))
    m, rho0, rho1, nu, k0, k1 = (th[i] for i in range(6))
    kappa = ca.if_else(x[0] <= 0, k1, k0)                           # (3.18): kappa1 for y <= 0
    damp = x[1] if damping_as_printed else x[1] - x[0]              # A9: forward Euler of y'
    y2 = 2 * x[1] - x[0] + Ts**2 / m * (-kappa * x[0] ** 3 - nu / Ts * damp + rho0 * w[0] + rho1 * ca.atan(w[0]))
    return ca.Function("msd_euler_truth_step", [x, w, th], [ca.vertcat(x[1], y2), y2])


@functools.cache
def rk4_truth_step(h: float) -> ca.Function:
    """(x = [y, y'], w = [u], theta) -> (x after one RK4 step h [s], y) of (3.16)-(3.17), u held (A10)."""
    x, w, th = ca.SX.sym("x", 2), ca.SX.sym("w", 1), ca.SX.sym("theta", len(THETA_NAMES))
    m, rho0, rho1, nu, k0, k1 = (th[i] for i in range(6))
    force = rho0 * w[0] + rho1 * ca.atan(w[0])

    def acc(p, v):
        return (-ca.if_else(p > 0, k0, k1) * p**3 - nu * v + force) / m   # (3.16): kappa0 for y > 0

    pos, vel = x[0], x[1]
    a1 = acc(pos, vel)
    a2 = acc(pos + 0.5 * h * vel, vel + 0.5 * h * a1)
    a3 = acc(pos + 0.5 * h * (vel + 0.5 * h * a1), vel + 0.5 * h * a2)
    a4 = acc(pos + h * (vel + 0.5 * h * a2), vel + h * a3)
    pos_n = pos + h * vel + h * h / 6 * (a1 + a2 + a3)
    vel_n = vel + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return ca.Function("msd_rk4_truth_step", [x, w, th], [ca.vertcat(pos_n, vel_n), pos_n])


@functools.cache
def _loop(step: ca.Function) -> StepLoop:
    return StepLoop(step)


def simulate_euler(theta, u, Ts: float, damping_as_printed: bool = False) -> np.ndarray:
    """Output y(0..n-1) of the forward-Euler recursion (3.19) from rest (the zero-error truth)."""
    u = np.asarray(u, dtype=float)
    n = u.size
    y = np.zeros(max(n, 2))
    if n > 2:
        loop = _loop(euler_truth_step(float(Ts), bool(damping_as_printed)))
        y[2:] = loop.run(np.zeros(2), u[: n - 2, None], np.asarray(theta, dtype=float))[:, 0]
    return y[:n]


def simulate_rk4(theta, u, Ts_model: float, Ts_truth: float) -> np.ndarray:
    """Truth (3.16)-(3.17) by RK4 with step Ts_truth, u held over each model period (A10);
    the output is sampled at k Ts_model, k = 0..n-1."""
    sub = int(round(Ts_model / Ts_truth))
    if sub < 1 or abs(sub * Ts_truth - Ts_model) > 1e-12:
        raise ValueError("the model sample time must be an integer multiple of the truth step")
    u = np.asarray(u, dtype=float)
    n = u.size
    y = np.zeros(max(n, 1))
    if n > 1:
        loop = _loop(rk4_truth_step(float(Ts_truth)))
        y[1:] = loop.run(np.zeros(2), u[: n - 1, None], np.asarray(theta, dtype=float), sub)[:, 0]
    return y[:n]
