"""Truth simulator: the physics-based hybrid automaton of Spiegel Sec. 2.2, RK4 at 100 ns.

Locations p1 build-up, p2 jetting, p3 relaxation (eq. 2.1-2.3). State x = [dh, dQ, dQdot]
(eq. 2.4): absolute [h, Q, Qdot] in p1/p3, [h - h_N, Q - Q_f, Qdot] in p2. Inputs (eq. 2.5):
V^2 in p1/p3, V^2 - V_h^2 in p2; the meniscus jetting model reads that p2 input d samples
late (eq. 2.30) from the voltage history, also before entry to jetting (errata A5). After
every RK4 step the transition function (2.40) is evaluated on y = [h, Q] and the reset
(2.43) applied before the next step (errata A6). An extra state integrates Q to the fluid
volume outside the nozzle, V(t) = V(0) + int Q (equal to eq. 2.17 in build-up).

One RK4 step is one CasADi function of the state, the held input and the parameters; the
trial runs it (substeps per sample, samples per trial) as compiled C, or in CasADi's virtual
machine where no C compiler works (sim_plants.stepper.StepLoop).
Leaving the model's validity is recorded inside the graph (first time, location, reason)
and raised as :class:`EjetValidityError` after the run.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from sim_plants.ejet import physics as ph
from sim_plants.ejet.params import EjetParams, load_yaml
from sim_plants.stepper import StepLoop

LOCATIONS = {1: "build-up", 2: "jetting", 3: "relaxation"}
VALIDITY = {
    1: "meniscus at or beyond the substrate (h <= h_N)",
    2: "meniscus outside the paraboloid field model (needs h < 0 and 4 h (h_N - h) / r_M^2 > 1, eq. 2.13)",
    3: "jetting entered again from relaxation (a second ejection; the model covers one)",
    4: "the trial starts beyond the critical meniscus h* (jetting before build-up ends)",
}
# z = [x1, x2, x3, location, volume, t, t_bad, reason, location_bad]
_N_Z = 9


class EjetValidityError(ValueError):
    """The truth trajectory left the model's validity; names the location and time."""

    def __init__(self, reason: int, location: int, time: float):
        self.reason, self.location, self.time = int(reason), int(location), float(time)
        super().__init__(f"e-jet model invalid in {LOCATIONS.get(self.location, '?')} at t = {1e3 * self.time:.4f} ms: "
                         f"{VALIDITY.get(self.reason, 'unknown reason')}")


@dataclass(frozen=True)
class Trajectory:
    """Sampled truth trajectory, samples k = 0..n-1 at t = k T_s (SI units)."""

    t: np.ndarray
    h: np.ndarray  # meniscus tip position [m]
    Q: np.ndarray  # flow out of the nozzle [m^3/s]
    volume: np.ndarray  # fluid volume outside the nozzle [m^3]
    location: np.ndarray  # 1, 2, 3
    meniscus_radius: float  # r_M [m]

    def transition_time(self, location: int) -> float:
        """First sample time in ``location`` [s] (nan if never)."""
        idx = np.flatnonzero(self.location == location)
        return float(self.t[idx[0]]) if idx.size else float("nan")

    @property
    def deposited_volume(self) -> float:
        """Volume that left the nozzle minus the final meniscus volume (eq. 2.17) [m^3]."""
        return float(self.volume[-1] + 0.5 * np.pi * self.meniscus_radius**2 * self.h[-1])


def _rhs13(p, x, V2, c_dE):
    Q = x[1]
    return ca.vertcat(ph.meniscus_velocity(p, Q), ph.flow_acceleration(p, x[0], Q, V2, c_dE, p.E_t_eq), 0)  # (2.20)


def _rhs2(p: EjetParams, x, u2, u2_delayed):
    return ca.vertcat(p.a_h0 * x[0] + p.b_h * u2_delayed, x[2], p.a_Q0 * x[1] + p.a_Q1 * x[2] + p.b_Q * u2)  # (2.31)


def _rk4(f, x, dt):
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


# The parameters the step reads (fields and derived properties of EjetParams, then E_t,eq of eq. 2.15), passed
# as its input theta so that one compiled step serves every parameter set (model errors, identification).
THETA_NAMES = ("h_N", "Q_f", "V_h", "c_dE", "h_star", "a_h0", "b_h", "a_Q0", "a_Q1", "b_Q", "meniscus_rate",
               "flow_inertance", "viscous_resistance", "rho", "g", "L", "gamma", "r_M", "epsilon", "c_Eeq", "E_t_eq")


def theta(p: EjetParams) -> np.ndarray:
    """The values of THETA_NAMES for the parameters p (SI units)."""
    return np.array([float(getattr(p, name)) for name in THETA_NAMES[:-1]] + [float(ph.field_equilibrium(p))])


@functools.cache
def step_function(dt: float) -> ca.Function:
    """One RK4 step of the automaton with transition, reset and validity bookkeeping.

    (z[9], w[2], theta) -> (z_next, z_next), with w = [V(t)^2, V(t - d T_s)^2] held over the step and
    theta = :func:`theta` of the parameters.
    """
    z = ca.SX.sym("z", _N_Z)
    w = ca.SX.sym("w", 2)
    th = ca.SX.sym("theta", len(THETA_NAMES))
    p = SimpleNamespace(**{name: th[i] for i, name in enumerate(THETA_NAMES)})
    x, loc, vol, t, t_bad, why, loc_bad = z[0:3], z[3], z[4], z[5], z[6], z[7], z[8]
    V2, V2_d = w[0], w[1]
    in2 = loc == 2
    c_dE = ca.if_else(loc == 1, p.c_dE, 1.0)  # c_dE = 1 in relaxation
    u2, u2_d = V2 - p.V_h**2, V2_d - p.V_h**2  # p2 input (eq. 2.5), delayed one (A5)
    x13 = _rk4(lambda s: _rhs13(p, s, V2, c_dE), x, dt)
    x2 = _rk4(lambda s: _rhs2(p, s, u2, u2_d), x, dt)
    xm = ca.if_else(in2, x2, x13)
    Q_abs = ca.if_else(in2, x[1] + p.Q_f, x[1])
    vol_n = vol + dt * Q_abs + 0.5 * dt * (ca.if_else(in2, xm[1] + p.Q_f, xm[1]) - Q_abs)  # trapezoid of Q
    h = ca.if_else(in2, xm[0] + p.h_N, xm[0])
    # transition (2.40)
    loc_n = ca.if_else(h < p.h_star, 2, ca.if_else(loc == 1, 1, 3))
    enter = ca.logic_and(loc_n == 2, loc != 2)
    leave = ca.logic_and(loc_n == 3, in2)
    # reset (2.43): entering jetting loads dQdot = [0 1 0] f1(x-, u-); leaving zeroes it
    qdot_f1 = ph.flow_acceleration(p, xm[0], xm[1], V2, c_dE, p.E_t_eq)
    x_enter = ca.vertcat(xm[0] - p.h_N, xm[1] - p.Q_f, xm[2] + qdot_f1)
    x_leave = ca.vertcat(xm[0] + p.h_N, xm[1] + p.Q_f, xm[2] - xm[2])
    x_n = ca.if_else(enter, x_enter, ca.if_else(leave, x_leave, xm))
    # validity of the new state
    h_n = ca.if_else(loc_n == 2, x_n[0] + p.h_N, x_n[0])
    physics_loc = loc_n != 2
    bad_field = ca.logic_and(physics_loc, ca.logic_or(h_n >= 0, ph.log_argument(p, h_n) <= 1))
    reason = ca.if_else(h_n <= p.h_N, 1, ca.if_else(bad_field, 2, ca.if_else(ca.logic_and(enter, loc == 3), 3, 0)))
    first = ca.logic_and(t_bad < 0, reason > 0)
    t_n = t + dt
    z_n = ca.cse(ca.vertcat(x_n, loc_n, vol_n, t_n, ca.if_else(first, t_n, t_bad), ca.if_else(first, reason, why),
                            ca.if_else(first, loc_n, loc_bad)))   # shared subexpressions computed once
    return ca.Function("ejet_rk4_step", [z, w, th], [z_n, z_n])


@functools.cache
def _step_loop(dt: float, backend: str) -> StepLoop:
    return StepLoop(step_function(dt), backend)


class TruthSimulator:
    """RK4 simulation of one ejection; input sampled (ZOH) at T_s, state sampled at T_s.

    Parameters
    ----------
    params : EjetParams
        Truth parameters.
    n_samples : int
        Samples per trial; the trial lasts n_samples T_s (293 samples = 14.65 ms).
    sample_time, rk4_step : float, optional
        T_s and the RK4 step [s] (params.yaml: 50 us, 100 ns); T_s must be a multiple.
    backend : {"auto", "compiled", "vm"}
        How :func:`step_function` runs over a trial (:class:`sim_plants.stepper.StepLoop`).
    """

    def __init__(self, params: EjetParams, n_samples: int, sample_time: float | None = None,
                 rk4_step: float | None = None, backend: str = "auto"):
        sim = load_yaml()["simulation"]
        self.params = params
        self.sample_time = float(sim["sample_time"] if sample_time is None else sample_time)
        self.rk4_step = float(sim["rk4_step"] if rk4_step is None else rk4_step)
        self.substeps = int(round(self.sample_time / self.rk4_step))
        if self.substeps < 1 or abs(self.substeps * self.rk4_step - self.sample_time) > 1e-9 * self.sample_time:
            raise ValueError(f"sample time {self.sample_time} s is not a multiple of the RK4 step {self.rk4_step} s")
        self.n_samples = int(n_samples)
        if self.n_samples < 2:
            raise ValueError("a trial needs at least 2 samples")
        if not params.h_eq >= params.h_star:
            raise EjetValidityError(4, 1, 0.0)
        self.stepper = _step_loop(self.rk4_step, backend)
        self.theta = theta(params)

    def initial_state(self) -> np.ndarray:
        p = self.params
        return np.array([p.h_eq, 0.0, 0.0, 1.0, p.volume_eq, 0.0, -1.0, 0.0, 0.0])  # (2.22)

    def simulate(self, V2) -> Trajectory:
        """Simulate one trial for squared voltages V2[k] held over [k T_s, (k+1) T_s) [V^2].

        Raises
        ------
        EjetValidityError
            If the trajectory leaves the model's validity (location and time in the message).
        """
        p = self.params
        V2 = np.asarray(V2, dtype=np.float64)
        if V2.shape != (self.n_samples,) or not np.all(np.isfinite(V2)) or np.any(V2 < 0):
            raise ValueError(f"V^2 must be {self.n_samples} finite non-negative samples")
        d = int(p.delay)
        V2_hist = np.concatenate([np.full(d, p.V_l**2), V2])[: self.n_samples]  # V(t - d T_s)^2, V_l before t=0
        W = np.column_stack([V2, V2_hist])[: self.n_samples - 1]
        z0 = self.initial_state()
        Z = np.vstack([z0, self.stepper.run(z0, W, self.theta, self.substeps)]).T
        if Z[6, -1] >= 0:
            raise EjetValidityError(int(Z[7, -1]), int(Z[8, -1]), float(Z[6, -1]))
        loc = np.rint(Z[3]).astype(int)
        jet = loc == 2
        return Trajectory(t=np.arange(self.n_samples) * self.sample_time, h=Z[0] + jet * p.h_N,
                          Q=Z[1] + jet * p.Q_f, volume=Z[4], location=loc, meniscus_radius=p.r_M)
