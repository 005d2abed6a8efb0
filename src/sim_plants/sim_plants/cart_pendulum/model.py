"""Equations of motion, forward-Euler recursion and inverse of the cart-pendulum (Ch. 4).

State x(k) = [y(k), y(k+1), z(k), z(k+1)] (tip position y, cart position z, in m), input
u(k) the ILC adjustment of the feedback reference (4.56), force c = kappa_0 (r + u) - K x (4.55).
The same code runs on floats (``math``) and CasADi symbols (truth step, control model, inverse),
selected by the ``lib`` argument; the truth recursion runs as compiled C (sim_plants.stepper.StepLoop).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sim_plants.stepper import StepLoop

N_THETA = 10  # Mc, Mp, H, dc, dp, kappa_0..kappa_4 (the parameters perturbed by 4.58)


@dataclass(frozen=True)
class CartPendulumParams:
    """Physical and feedback parameters (SI units, Table 4.1)."""

    cart_mass: float
    pendulum_mass: float
    half_length: float
    cart_damping: float
    pendulum_damping: float
    gains: tuple[float, float, float, float, float]

    @classmethod
    def from_dict(cls, d: dict) -> CartPendulumParams:
        return cls(float(d["cart_mass"]), float(d["pendulum_mass"]), float(d["half_length"]),
                   float(d["cart_damping"]), float(d["pendulum_damping"]), tuple(float(g) for g in d["gains"]))

    def vector(self) -> np.ndarray:
        return np.array([self.cart_mass, self.pendulum_mass, self.half_length, self.cart_damping,
                         self.pendulum_damping, *self.gains])

    @classmethod
    def from_vector(cls, v) -> CartPendulumParams:
        v = [float(a) for a in v]
        return cls(v[0], v[1], v[2], v[3], v[4], tuple(v[5:10]))

    def perturbed(self, e) -> CartPendulumParams:
        """theta_i (1 + e_i) (eq. 4.58)."""
        return CartPendulumParams.from_vector(self.vector() * (1.0 + np.asarray(e, dtype=float)))


class _Math:
    sin, cos, sqrt = math.sin, math.cos, math.sqrt


class _Casadi:
    sin, cos, sqrt = ca.sin, ca.cos, ca.sqrt


def accelerations(x, c, th: CartPendulumParams, Ts: float, g: float, lib=_Math):
    """(y'', z'') from state x and force c [N] (eq. 4.48-4.53); psi from y - z = 2H sin psi (4.50)."""
    y0, y1, z0, z1 = x[0], x[1], x[2], x[3]
    Mc, Mp, H, dc, dp = th.cart_mass, th.pendulum_mass, th.half_length, th.cart_damping, th.pendulum_damping
    s = (y0 - z0) / (2 * H)
    co = lib.sqrt(1 - s * s)  # |psi| < 90 deg
    yd, zd = (y1 - y0) / Ts, (z1 - z0) / Ts  # (4.53)
    psid = (yd - zd) / (2 * H * co)  # (4.51)
    den = 4 * (Mc + Mp) - 3 * Mp * co * co
    psidd = -3 * (H * Mp * c * co + dp * (Mc + Mp) * psid + H * H * Mp * Mp * s * co * psid * psid
                  + g * H * (Mc * Mp + Mp * Mp) * s - dc * H * Mp * co * zd) / (H * H * Mp * den)  # (4.48)
    zdd = (4 * H * c + 3 * dp * co * psid + 4 * H * H * Mp * s * psid * psid + 3 * g * H * Mp * s * co
           - 4 * dc * H * zd) / (H * den)  # (4.49)
    ydd = zdd + 2 * H * (co * psidd - s * psid * psid)  # y = z + 2H sin psi, cf. (4.52)
    return ydd, zdd


def force(x, r, u, th: CartPendulumParams):
    """Full-state feedback c = kappa_0 (r + u) - [kappa_1..kappa_4] x (eq. 4.55-4.56)."""
    k = th.gains
    return k[0] * (r + u) - (k[1] * x[0] + k[2] * x[1] + k[3] * x[2] + k[4] * x[3])


def euler_step(x, ydd, zdd, Ts):
    """x(k+1) from the accelerations at k (eq. 4.54)."""
    return (x[1], ydd * Ts * Ts + 2 * x[1] - x[0], x[3], zdd * Ts * Ts + 2 * x[3] - x[2])


def casadi_step(th: CartPendulumParams, Ts: float, g: float) -> ca.Function:
    """Control-model recursion (x, u, p = [r(k)]) -> x(k+1) as a CasADi function."""
    x, u, p = ca.MX.sym("x", 4), ca.MX.sym("u"), ca.MX.sym("p", 1)
    ydd, zdd = accelerations(x, force(x, p[0], u, th), th, Ts, g, _Casadi)
    return ca.Function("cart_pendulum_step", [x, u, p], [ca.vertcat(*euler_step(x, ydd, zdd, Ts))])


def casadi_output() -> ca.Function:
    x = ca.MX.sym("x", 4)
    return ca.Function("tip_position", [x], [x[0]])


def casadi_inverse(th: CartPendulumParams, Ts: float, g: float, max_angle: float):
    """(f_eta, f_u, guard) of the inverse (eq. 4.4-4.7), eta = [z(k), z(k+1)], Y = y(k..k+2).

    y'' is affine in c, which is affine in u, so f^{mu-1} is explicit (extraction A25):
    c = (y''_req - a) / b with a = y''(c = 0), b = y''(1) - y''(0).
    The guard is sin^2(max_angle) - sin^2(psi) (> 0 away from the singular angle).
    """
    eta, Y, p = ca.MX.sym("eta", 2), ca.MX.sym("Y", 3), ca.MX.sym("p", 1)
    x = [Y[0], Y[1], eta[0], eta[1]]
    ydd_req = (Y[2] - 2 * Y[1] + Y[0]) / (Ts * Ts)  # (4.54) solved for y''
    a, _ = accelerations(x, 0.0, th, Ts, g, _Casadi)
    b = accelerations(x, 1.0, th, Ts, g, _Casadi)[0] - a
    c = (ydd_req - a) / b
    k = th.gains
    u = (c + k[1] * x[0] + k[2] * x[1] + k[3] * x[2] + k[4] * x[3]) / k[0] - p[0]  # (4.55) solved for u
    _, zdd = accelerations(x, c, th, Ts, g, _Casadi)
    eta_next = ca.vertcat(eta[1], zdd * Ts * Ts + 2 * eta[1] - eta[0])
    s = (Y[0] - eta[0]) / (2 * th.half_length)
    args = [eta, Y, p]
    return (ca.Function("f_eta", args, [eta_next]), ca.Function("f_u", args, [u]),
            ca.Function("guard", args, [math.sin(max_angle) ** 2 - s * s]))


@functools.cache
def truth_step(Ts: float, g: float) -> ca.Function:
    """One step of the recursion (x, w = [r(k), u(k), omega_c(k)], theta = params.vector()) -> (x(k+1), x(k+1)).

    Force (4.55)-(4.56) plus the force noise omega_c [N], accelerations (4.48)-(4.53), forward Euler (4.54);
    the pendulum leaving |psi| < 90 deg makes x(k+1) NaN.
    """
    x, w, th = ca.SX.sym("x", 4), ca.SX.sym("w", 3), ca.SX.sym("theta", N_THETA)
    params = CartPendulumParams(th[0], th[1], th[2], th[3], th[4], tuple(th[5 + i] for i in range(5)))
    c = force(x, w[0], w[1], params) + w[2]
    x_next = ca.vertcat(*euler_step(x, *accelerations(x, c, params, Ts, g, _Casadi), Ts))
    return ca.Function("cart_pendulum_truth_step", [x, w, th], [x_next, x_next])


@functools.cache
def _truth_loop(Ts: float, g: float) -> StepLoop:
    return StepLoop(truth_step(Ts, g))


def simulate(th: CartPendulumParams, r, u, Ts: float, g: float, force_noise=None) -> np.ndarray:
    """States x(0..n-1) (n x 4) of the recursion from x(0) = 0 for reference r and input u
    (length n), with optional additive force noise omega_c(k) [N]. Raises ValueError if
    the pendulum leaves |psi| < 90 deg."""
    n = len(r)
    noise = np.zeros(n) if force_noise is None else np.asarray(force_noise, dtype=float)
    W = np.column_stack([np.asarray(r, dtype=float), np.asarray(u, dtype=float), noise])[: n - 1]
    X = np.vstack([np.zeros((1, 4)), _truth_loop(float(Ts), float(g)).run(np.zeros(4), W, th.vector())])
    bad = np.flatnonzero(~np.all(np.isfinite(X), axis=1))
    if bad.size:
        raise ValueError(f"cart-pendulum left the valid range |psi| < 90 deg at k={bad[0] - 1}")
    return X
