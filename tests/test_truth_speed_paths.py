"""The compiled truth loops (sim_plants.stepper.StepLoop, issue 15) against the implementations they replaced.

The oracles below are the pure-Python / CasADi-VM truth loops as they were on main before the step functions
were compiled (deleted from src, kept here only as test oracles): printhead truth loop, e-jet RK4 automaton with
the parameters as graph constants, cart-pendulum recursion on floats, MSD forward-Euler and RK4 truths. Each
new path must match its oracle to 1e-9 relative, on both back-ends (compiled C and CasADi's virtual machine).
"""

from __future__ import annotations

import math
import operator
import os
import shutil

import casadi as ca
import numpy as np
import pytest

from sim_plants.cart_pendulum import model as cp
from sim_plants.cart_pendulum.setup import NOMINAL as CP_NOMINAL
from sim_plants.cart_pendulum.setup import CartPendulumSetup
from sim_plants.ejet import physics as ph
from sim_plants.ejet.params import EjetParams
from sim_plants.ejet.setup import nominal_pulse
from sim_plants.ejet.truth import EjetValidityError, TruthSimulator
from sim_plants.msd import model as msd
from sim_plants.msd.setup import NOMINAL as MSD_NOMINAL
from sim_plants.printhead.models import TruthLoop, _round_half_even
from sim_plants.printhead.setup import PrintheadSetup
from sim_plants.stepper import StepLoop

RTOL = 1e-9
HAS_CC = shutil.which(os.environ.get("CC") or "cc") is not None
BACKENDS = [pytest.param("compiled", marks=pytest.mark.skipif(not HAS_CC, reason="no C compiler")), "vm"]


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


# --- oracles (the implementations before issue 15) ----------------------------------------------------------------
def printhead_oracle(loop: TruthLoop, reference, u, rng):
    """The pure-Python printhead truth loop, noise drawn as (process, measurement) blocks."""
    n = u.size
    w_c = loop.process_std * rng.standard_normal(n) if loop.process_std else np.zeros(n)
    w_y = loop.measurement_std * rng.standard_normal(n) if loop.measurement_std else np.zeros(n)
    p, c, mul = loop.plant, loop.ctrl, operator.mul
    Cp, Cc, Dc = p.C.tolist(), c.C.tolist(), c.D.tolist()
    plant_rows, ctrl_rows = list(zip(p.A.tolist(), p.B.tolist())), list(zip(c.A.tolist(), c.B.tolist()))
    xp, xc = [0.0] * p.B.size, [0.0, 0.0, 0.0]
    y_true, y_meas = [0.0] * n, [0.0] * n
    res, r, uw, wy = loop.resolution, np.asarray(reference, float).tolist(), (u + w_c).tolist(), w_y.tolist()
    for k in range(n):
        y = sum(map(mul, Cp, xp))
        y_true[k] = y
        ym = (res * round(y / res) if res else y) + wy[k]
        y_meas[k] = ym
        e = r[k] - ym
        q = 0 if abs(xc[2]) <= c.e_switch else 1
        cmd = sum(map(mul, Cc[q], xc)) + Dc[q] * e + uw[k]
        xp = [sum(map(mul, row, xp)) + b * cmd for row, b in plant_rows]
        xc = [sum(map(mul, row, xc)) + b * e for row, b in ctrl_rows]
    return np.array(y_true), np.array(y_meas)


def _ejet_oracle_step(p: EjetParams, dt: float) -> ca.Function:
    """The e-jet RK4 step with the parameters as graph constants (z[9], w[2]) -> z_next."""
    z, w = ca.SX.sym("z", 9), ca.SX.sym("w", 2)
    x, loc, vol, t, t_bad, why, loc_bad = z[0:3], z[3], z[4], z[5], z[6], z[7], z[8]
    V2, V2_d = w[0], w[1]
    in2 = loc == 2
    c_dE = ca.if_else(loc == 1, p.c_dE, 1.0)
    u2, u2_d = V2 - p.V_h**2, V2_d - p.V_h**2

    def rk4(f, x):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    x13 = rk4(lambda s: ca.vertcat(ph.meniscus_velocity(p, s[1]), ph.flow_acceleration(p, s[0], s[1], V2, c_dE), 0),
              x)
    x2 = rk4(lambda s: ca.vertcat(p.a_h0 * s[0] + p.b_h * u2_d, s[2], p.a_Q0 * s[1] + p.a_Q1 * s[2] + p.b_Q * u2), x)
    xm = ca.if_else(in2, x2, x13)
    Q_abs = ca.if_else(in2, x[1] + p.Q_f, x[1])
    vol_n = vol + dt * Q_abs + 0.5 * dt * (ca.if_else(in2, xm[1] + p.Q_f, xm[1]) - Q_abs)
    h = ca.if_else(in2, xm[0] + p.h_N, xm[0])
    loc_n = ca.if_else(h < p.h_star, 2, ca.if_else(loc == 1, 1, 3))
    enter = ca.logic_and(loc_n == 2, loc != 2)
    leave = ca.logic_and(loc_n == 3, in2)
    qdot_f1 = ph.flow_acceleration(p, xm[0], xm[1], V2, c_dE)
    x_enter = ca.vertcat(xm[0] - p.h_N, xm[1] - p.Q_f, xm[2] + qdot_f1)
    x_leave = ca.vertcat(xm[0] + p.h_N, xm[1] + p.Q_f, xm[2] - xm[2])
    x_n = ca.if_else(enter, x_enter, ca.if_else(leave, x_leave, xm))
    h_n = ca.if_else(loc_n == 2, x_n[0] + p.h_N, x_n[0])
    bad_field = ca.logic_and(loc_n != 2, ca.logic_or(h_n >= 0, ph.log_argument(p, h_n) <= 1))
    reason = ca.if_else(h_n <= p.h_N, 1, ca.if_else(bad_field, 2, ca.if_else(ca.logic_and(enter, loc == 3), 3, 0)))
    first = ca.logic_and(t_bad < 0, reason > 0)
    t_n = t + dt
    z_n = ca.vertcat(x_n, loc_n, vol_n, t_n, ca.if_else(first, t_n, t_bad), ca.if_else(first, reason, why),
                     ca.if_else(first, loc_n, loc_bad))
    return ca.Function("oracle_step", [z, w], [z_n])


def ejet_oracle(sim: TruthSimulator, V2) -> np.ndarray:
    """The state samples Z (9 x n) of the e-jet trial by the former mapaccum graph in CasADi's VM."""
    p, n = sim.params, sim.n_samples
    z, w = ca.MX.sym("z", 9), ca.MX.sym("w", 2)
    zs = _ejet_oracle_step(p, sim.rk4_step).mapaccum(sim.substeps)(z, ca.repmat(w, 1, sim.substeps))
    trial = ca.Function("sample", [z, w], [zs[:, -1]]).mapaccum(n - 1)
    hist = np.concatenate([np.full(int(p.delay), p.V_l**2), V2])[:n]
    z0 = sim.initial_state()
    return np.hstack([z0[:, None], np.asarray(trial(z0, np.vstack([V2, hist])[:, : n - 1]))])


def cart_pendulum_oracle(th, r, u, Ts, g, force_noise):
    n = len(r)
    X, x = np.zeros((n, 4)), (0.0, 0.0, 0.0, 0.0)
    for k in range(n - 1):
        c = cp.force(x, r[k], u[k], th) + force_noise[k]
        try:
            ydd, zdd = cp.accelerations(x, c, th, Ts, g)
        except (ValueError, ZeroDivisionError):
            raise ValueError(f"cart-pendulum left the valid range |psi| < 90 deg at k={k}") from None
        x = cp.euler_step(x, ydd, zdd, Ts)
        X[k + 1] = x
    return X


def msd_euler_oracle(theta, u, Ts, damping_as_printed):
    m, rho0, rho1, nu, k0, k1 = theta
    y = np.zeros(len(u) + 1)
    for k in range(len(u) - 1):
        kappa = k1 if y[k] <= 0 else k0
        damp = y[k + 1] if damping_as_printed else y[k + 1] - y[k]
        y[k + 2] = 2 * y[k + 1] - y[k] + Ts**2 / m * (-kappa * y[k] ** 3 - nu / Ts * damp + rho0 * u[k]
                                                      + rho1 * math.atan(u[k]))
    return y[: len(u)]


def msd_rk4_oracle(theta, u, sub, h):
    m, rho0, rho1, nu, k0, k1 = theta
    y, pos, vel = np.zeros(len(u)), 0.0, 0.0
    for k in range(len(u) - 1):
        force = rho0 * u[k] + rho1 * math.atan(u[k])

        def acc(p, v, force=force):
            return (-(k0 if p > 0 else k1) * p**3 - nu * v + force) / m

        for _ in range(sub):
            a1 = acc(pos, vel)
            a2 = acc(pos + 0.5 * h * vel, vel + 0.5 * h * a1)
            a3 = acc(pos + 0.5 * h * (vel + 0.5 * h * a1), vel + 0.5 * h * a2)
            a4 = acc(pos + h * (vel + 0.5 * h * a2), vel + h * a3)
            pos, vel = pos + h * vel + h * h / 6 * (a1 + a2 + a3), vel + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        y[k + 1] = pos
    return y


# --- the new paths against the oracles ------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("options", [{}, {"noise": False}, {"encoder": False}, {"gain_scale": 1.25}])
def test_printhead_truth_matches_the_python_loop(backend, options):
    r = PrintheadSetup().default_reference()
    u = 0.5 * np.random.default_rng(5).standard_normal(r.size)   # the loop switches between both gains
    loop = TruthLoop(backend=backend, **options)
    assert loop.stepper.backend == backend
    got = loop.simulate(r, u, np.random.default_rng(2))
    want = printhead_oracle(loop, r, u, np.random.default_rng(2))
    assert _rel(got[0], want[0]) < RTOL and _rel(got[1], want[1]) < RTOL


@pytest.mark.parametrize("x", [0.5, 1.5, 2.5, -0.5, -1.5, -2.5, 3.2, -3.7, 4.9999999, 0.0, -0.0, 1e4 + 0.5])
def test_encoder_rounding_is_python_round_half_even(x):
    assert float(_round_half_even(ca.DM(x))) == round(x)


@pytest.mark.parametrize("backend", BACKENDS)
def test_ejet_truth_matches_the_former_graph(backend):
    p = EjetParams.from_file(mu=0.3 * 0.9, Q_f=8e-12 * 1.1)     # a model-error truth: theta, not constants
    n = 293
    V2 = nominal_pulse(p, n) + p.V_l**2
    sim = TruthSimulator(p, n, backend=backend)
    traj, Z = sim.simulate(V2), ejet_oracle(sim, V2)
    jet = Z[3] == 2
    assert np.array_equal(traj.location, np.rint(Z[3]).astype(int)) and set(traj.location) == {1, 2, 3}
    assert _rel(traj.h, Z[0] + jet * p.h_N) < RTOL and _rel(traj.Q, Z[1] + jet * p.Q_f) < RTOL
    assert _rel(traj.volume, Z[4]) < RTOL


@pytest.mark.parametrize("backend", BACKENDS)
def test_ejet_validity_error_is_the_former_graphs(backend):
    p = EjetParams.from_file()
    n = 120
    V2 = np.full(n, 2000.0**2)                                   # drives the meniscus to the substrate
    sim = TruthSimulator(p, n, backend=backend)
    Z = ejet_oracle(sim, V2)
    assert Z[6, -1] >= 0                                         # the oracle records the violation too
    with pytest.raises(EjetValidityError) as err:
        sim.simulate(V2)
    assert (err.value.reason, err.value.location) == (int(Z[7, -1]), int(Z[8, -1]))
    assert err.value.time == pytest.approx(Z[6, -1], rel=1e-12)


def test_cart_pendulum_truth_matches_the_float_recursion():
    setup = CartPendulumSetup()
    r = setup.default_reference()
    rng = np.random.default_rng(3)
    for _ in range(3):
        th = CP_NOMINAL.perturbed(0.05 * rng.standard_normal(cp.N_THETA))
        u, noise = 0.02 * np.sin(0.05 * np.arange(r.size)), 0.0315 * rng.standard_normal(r.size)
        got = cp.simulate(th, r, u, 0.016, 9.8, noise)
        assert _rel(got, cart_pendulum_oracle(th, r, u, 0.016, 9.8, noise)) < RTOL


def test_cart_pendulum_leaves_the_valid_range_at_the_same_sample():
    r, u, zero = np.zeros(200), np.r_[np.zeros(50), np.full(150, 0.9)], np.zeros(200)
    with pytest.raises(ValueError) as want:
        cart_pendulum_oracle(CP_NOMINAL, r, u * 3, 0.016, 9.8, zero)
    with pytest.raises(ValueError, match="valid range") as got:
        cp.simulate(CP_NOMINAL, r, u * 3, 0.016, 9.8)
    assert str(got.value) == str(want.value)


@pytest.mark.parametrize("damping_as_printed", [False, True])
def test_msd_truths_match_the_python_loops(damping_as_printed):
    rng = np.random.default_rng(4)
    theta = MSD_NOMINAL * (1 + 0.1 * rng.standard_normal(6))
    u = np.sin(0.02 * np.arange(951)) + 0.3 * rng.standard_normal(951)
    assert _rel(msd.simulate_euler(theta, u, 0.01, damping_as_printed),
                msd_euler_oracle(theta, u, 0.01, damping_as_printed)) < RTOL
    assert _rel(msd.simulate_rk4(theta, u, 0.01, 0.001), msd_rk4_oracle(theta, u, 10, 0.001)) < RTOL
    for n in (0, 1, 2, 3):                                       # the first samples are the rest state
        assert np.array_equal(msd.simulate_euler(theta, u[:n], 0.01), msd_euler_oracle(theta, u[:n], 0.01, False))
        assert np.array_equal(msd.simulate_rk4(theta, u[:n], 0.01, 0.001), msd_rk4_oracle(theta, u[:n], 10, 0.001))


# --- StepLoop itself ------------------------------------------------------------------------------------------
def _toy_step() -> ca.Function:
    """x+ = A(theta) x + b w, y = [sin x0, w x1] (a nonlinear output; w has two channels)."""
    x, w, th = ca.SX.sym("x", 2), ca.SX.sym("w", 2), ca.SX.sym("theta", 4)
    x_next = ca.vertcat(th[0] * x[0] + th[1] * x[1] + w[0], th[2] * x[0] + th[3] * x[1] + w[1])
    return ca.Function("toy_truth_step", [x, w, th], [x_next, ca.vertcat(ca.sin(x[0]), w[0] * x[1])])


def _toy_reference(x0, W, theta, substeps):
    A, x, Y = np.reshape(theta, (2, 2)), np.array(x0, float), []
    for w in W:
        for _ in range(substeps):
            y = [np.sin(x[0]), w[0] * x[1]]
            x = A @ x + w
        Y.append(y)
    return np.array(Y)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("substeps", [1, 3])
def test_step_loop_runs_the_step_over_the_trial(backend, substeps, tmp_path, monkeypatch):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path))
    loop = StepLoop(_toy_step(), backend)
    W = np.random.default_rng(0).standard_normal((50, 2))
    theta = [0.5, 0.1, -0.2, 0.7]
    Y = loop.run([1.0, -2.0], W, theta, substeps)
    np.testing.assert_allclose(Y, _toy_reference([1.0, -2.0], W, theta, substeps), rtol=1e-13, atol=1e-15)


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_compiled_library_is_cached_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path))
    StepLoop(_toy_step(), "compiled")
    libs = sorted((tmp_path / "truth").glob("toy_truth_step-*.so"))
    assert len(libs) == 1
    stamp = libs[0].stat().st_mtime_ns
    monkeypatch.setenv("PATH", str(tmp_path))                     # no compiler: a rebuild would fail
    loop = StepLoop(_toy_step(), "compiled")
    assert loop.backend == "compiled" and libs[0].stat().st_mtime_ns == stamp


def test_missing_compiler_is_an_error_or_falls_back_to_the_vm(tmp_path, monkeypatch):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler")
    with pytest.raises(RuntimeError, match="no C compiler 'no-such-compiler'"):
        StepLoop(_toy_step(), "compiled")
    with pytest.warns(RuntimeWarning, match="virtual machine"):
        loop = StepLoop(_toy_step())
    assert loop.backend == "vm"
    W = np.ones((4, 2))
    np.testing.assert_allclose(loop.run([0.0, 0.0], W, [1, 0, 0, 1]), _toy_reference([0, 0], W, [1, 0, 0, 1], 1))


def test_step_loop_refuses_bad_arguments():
    with pytest.raises(ValueError, match="backend must be one of"):
        StepLoop(_toy_step(), "jit")
    x = ca.SX.sym("x")
    with pytest.raises(ValueError, match="must map \\(x, w, theta\\) to \\(x_next, y\\)"):
        StepLoop(ca.Function("bad", [x], [x]), "vm")
    with pytest.raises(ValueError, match="theta 4 values, got 2 and 3"):
        StepLoop(_toy_step(), "vm").run([0.0, 0.0], np.ones((3, 2)), [1.0, 2.0, 3.0])
