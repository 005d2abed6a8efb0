"""Cart-pendulum of Spiegel Ch. 4 (Table 4.1, eq. 4.48-4.58): linearisation anchors, NILC
blow-up, ILILC vs gradient ILC over a reduced Monte Carlo, guards.

The reference and trial length are a documented SURROGATE (params.yaml; the dissertation's
reference is only Fig. 4.2), so Table 4.2 is matched in direction and rough size only.
"""

import json
import os
import subprocess

import casadi as ca
import numpy as np
import pytest

from ilc_core.inversion import InversionError
from ilc_core.law import LawError
from sim_plants.cart_pendulum import model as cp
from sim_plants.cart_pendulum.setup import NOMINAL, TS, CartPendulumSetup, G
from sim_plants.experiment import run_experiment
from sim_plants.trial_loop import ExperimentError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SETUP = CartPendulumSetup()
REF = SETUP.default_reference()
TOL = 5e-4  # convergence tolerance on NRMSE (Sec. 4.4.3)


def nrmse(y):
    """Eq. 4.59 on the lifted samples: RMS(e) / ||r||_inf."""
    return float(np.sqrt(np.mean((REF[2:] - y[2:]) ** 2)) / np.max(np.abs(REF)))


def _linearisation():
    step = cp.casadi_step(NOMINAL, TS, G)
    x, u = ca.MX.sym("x", 4), ca.MX.sym("u")
    xn = step(x, u, 0.0)
    A = np.asarray(ca.Function("A", [x, u], [ca.jacobian(xn, x)])(np.zeros(4), 0.0))
    B = np.asarray(ca.Function("B", [x, u], [ca.jacobian(xn, u)])(np.zeros(4), 0.0)).ravel()
    return A, B, np.array([1.0, 0.0, 0.0, 0.0])


def test_linearisation_matches_the_extraction_anchors():
    A, B, C = _linearisation()
    poles = np.linalg.eigvals(A)
    want = [0.6407 + 0.2247j, 0.6407 - 0.2247j, 0.9035 + 0.0584j, 0.9035 - 0.0584j]
    for p in want:
        assert np.min(np.abs(poles - p)) < 1e-4
    assert abs(C @ B) < 1e-15 and C @ A @ B == pytest.approx(-0.14336, abs=1e-5)  # mu = 2
    assert C @ np.linalg.solve(np.eye(4) - A, B) == pytest.approx(1.05, abs=1e-3)  # DC gain 630/600
    inv = SETUP.inverse(REF)
    np.testing.assert_allclose(np.sort(np.diag(inv.dich.A_tilde)), [0.8798, 1.1392], atol=1e-4)  # zeros


def test_input_gain_vanishes_at_the_singular_angle():
    # d y''/d c is proportional to 4 - 6 cos^2 psi: zero at arccos(sqrt(2/3)) = 35.26 deg (A25)
    for deg, sign in ((30.0, -1), (40.0, 1)):
        s = np.sin(np.radians(deg))
        x = (2 * NOMINAL.half_length * s, 2 * NOMINAL.half_length * s, 0.0, 0.0)
        gain = cp.accelerations(x, 1.0, NOMINAL, TS, G)[0] - cp.accelerations(x, 0.0, NOMINAL, TS, G)[0]
        assert np.sign(gain) == sign


def test_newton_ilc_blows_up():
    law = SETUP.make_law("newton", REF)
    truth = SETUP.truth(REF, seed=0)
    u0 = law.initial_input()
    y0 = truth.run_trial(u0).output
    try:
        u1 = law.update(u0, y0)
        blown = np.max(np.abs(u1)) > 1e6  # metres of reference adjustment
    except LawError:
        blown = True  # non-finite: refused, never published
    assert law.last_condition >= 1e12  # Sec. 4.4.4: cond 1E17
    assert blown


def test_experiment_names_the_trial_and_law_when_newton_topples_the_truth():
    """The Newton feedforward of trial 0 makes the truth pendulum fall in trial 1; the offline
    experiment stops with the cause, the law and the NRMSE of the completed trial."""
    cause = r"trial 1 of cart-pendulum \(newton\).*valid range.*completed trials: 0\.1"
    with pytest.raises(ExperimentError, match=cause):
        run_experiment("cart-pendulum", "newton", 3, seed=0)


def test_inverse_of_the_reference_on_the_control_model_is_close():
    inv = SETUP.inverse(REF)
    u = inv.lifting.full_input(inv.value(REF[2:]))
    y = SETUP.control_model(REF).simulate(u)
    assert nrmse(y) < 0.05  # one Picard iteration from the warm start (m_final = 1)
    assert nrmse(y) < 0.2 * nrmse(SETUP.control_model(REF).simulate(np.zeros(REF.size)))


def test_singular_angle_guard_and_nan_are_refused():
    law = SETUP.make_law("ililc", REF)
    u = law.initial_input()
    y = REF.copy()
    y[200:] += 0.3  # a measured jump no pendulum under |psi| < 30 deg can produce
    with pytest.raises(InversionError, match="singular angle"):
        law.update(u, y)
    y = REF.copy()
    y[5] = np.inf
    with pytest.raises(LawError, match="non-finite"):
        law.update(u, y)
    assert law.trial == 0
    refused = r"unknown option\(s\) mfinal for law 'ililc' on plant 'cart-pendulum'; ililc takes: m_final"
    with pytest.raises(LawError, match=refused):
        SETUP.make_law("ililc", REF, {"mfinal": 2})
    for bad in ("abc", 0, 1.5):
        with pytest.raises(LawError, match="m_final"):
            SETUP.make_law("ililc", REF, {"m_final": bad})


def _run(law, truth, trials):
    law.set_state({"law": law.name, "trial": 0})
    u, out = law.initial_input(), []
    for j in range(trials):
        try:
            y = truth.run_trial(u).output
        except ValueError:  # the truth pendulum fell over: diverged
            return np.r_[out, np.full(trials - j, np.inf)]
        out.append(nrmse(y))
        if j < trials - 1:
            try:
                u = law.update(u, y)
            except LawError:  # a diverging run that the law refused to continue
                return np.r_[out, np.full(trials - 1 - j, np.inf)]
    return np.array(out)


def _l_star(n):
    """First trial from which NRMSE < TOL for all later trials (Sec. 4.4.3), or None."""
    below = n < TOL
    if not below[-1]:
        return None
    i = n.size - 1
    while i > 0 and below[i - 1]:
        i -= 1
    return i


def test_ililc_converges_faster_than_gradient_ilc_reduced_monte_carlo():
    """Table 4.2 in direction and rough size. Reduced Monte Carlo: 5 bins of ||e_theta|| on
    [0, 0.1] x 6 truth models (dissertation: 20 x 50) and 25 trials (dissertation: 50)."""
    bins, per_bin, trials = 5, 6, 25
    laws = {k: SETUP.make_law(k, REF) for k in ("ililc", "gradient")}
    ratios = {k: [] for k in laws}
    converged = {k: 0 for k in laws}
    first = {k: [] for k in laws}
    for b in range(bins):
        for m in range(per_bin):
            seed = 100 * b + m
            norm = 0.1 * (b + np.random.default_rng(seed).uniform()) / bins
            runs = {k: _run(law, SETUP.truth(REF, seed=seed, model_error=norm), trials) for k, law in laws.items()}
            stars = {k: _l_star(v) for k, v in runs.items()}
            for k in laws:
                converged[k] += stars[k] is not None
            if all(s is not None for s in stars.values()):  # the set C of eq. 4.60
                for k, v in runs.items():
                    ratios[k].extend(v[1 : stars[k] + 1] / v[: stars[k]])
                    first[k].append(stars[k])
    R = {k: float(np.mean(v)) for k, v in ratios.items()}
    assert len(first["ililc"]) >= bins * per_bin // 2
    assert R["ililc"] < R["gradient"]  # 0.41 < 0.76 in Table 4.2
    assert 0.1 < R["ililc"] < 0.6 and R["ililc"] / R["gradient"] < 0.8
    assert np.mean(first["ililc"]) < np.mean(first["gradient"])
    assert converged["ililc"] >= 0.7 * converged["gradient"]  # dissertation: 97 %


def test_cli_experiment_json():
    out = subprocess.run([os.path.join(ROOT, "ilc"), "experiment", "cart-pendulum", "--law", "ililc",
                          "--trials", "3", "--seed", "1", "--model-error", "0.02", "--json"],
                         capture_output=True, text=True, timeout=120, check=True)
    result = json.loads(out.stdout)
    assert result["plant"] == "cart-pendulum" and result["law"] == "ililc"
    nr = [t["nrmse"] for t in result["trials"]]
    assert nr[2] < 0.1 * nr[0]


def test_ililc_learning_matrix_jvp_equals_the_dense_jacobian():
    inv = SETUP.inverse(REF)
    y = REF[2:] + 5e-5 * np.random.default_rng(0).standard_normal(REF.size - 2)
    e = 1e-3 * np.random.default_rng(1).standard_normal(REF.size - 2)
    L = inv.jacobian(y)  # eq. 4.19, dense oracle
    assert np.linalg.norm(inv.jvp(y, e) - L @ e) <= 1e-9 * np.linalg.norm(L @ e)
