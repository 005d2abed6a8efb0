"""Laws on lifted models/inverses: eq. 3.7, 3.15, 4.19, 4.47, 5.80-5.81, A.2; O(N) vs dense
oracles, state round trip, rollback on bad input."""

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ss

from ilc_core.inversion import LtiStableInverse
from ilc_core.law import LawError
from ilc_core.laws.filtered import LiftedPTypeLaw, ZeroPhaseFilter
from ilc_core.laws.gradient import GradientLaw
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.laws.newton import NewtonLaw
from ilc_core.laws.prior_art import PriorArtLaw
from ilc_core.laws.stable_inversion import StableInversionLaw
from ilc_core.nonlinear import Lifting, LinearLiftedMap
from ilc_core.persist import load_state, save_state
from sim_plants.lti_nmp.setup import A, B, C, lifted_matrix

N = 120
LP = ([0.093, 0.093, 0.0], [1.0, -1.31, 0.50])  # C^LP of Table 5.1 (control model), eq. 5.64


def _reference(n=N):
    k = np.arange(n)
    lead = n // 6
    return np.sin(np.pi * np.clip((k - lead) / (n - 2 * lead), 0, 1)) ** 2


def _model(n=N):
    return LinearLiftedMap(Lifting(n, 1), lifted_matrix(n), name="App. A model")


def test_zero_phase_filter_is_IFIF_and_symmetric():
    q = ZeroPhaseFilter(*LP)
    n = 50
    h = ss.lfilter([0.093, 0.093], LP[1], np.eye(n)[0])  # b (1 + z^-1) / (1 + a1 z^-1 + a2 z^-2)
    assert h[0] == 0.093  # relative degree 0: h[0] = b (A32)
    F = sla.toeplitz(h, np.zeros(n))  # lower-triangular Toeplitz
    I = np.eye(n)[::-1]
    Q = q.matrix(n)
    np.testing.assert_allclose(Q, I @ F @ I @ F, atol=1e-15)  # eq. 5.80
    np.testing.assert_allclose(Q, Q.T, atol=1e-15)  # I F I = F^T, so Q = F^T F: zero phase
    with pytest.raises(LawError, match="stable"):
        ZeroPhaseFilter([1.0], [1.0, -1.5])


def test_filtered_update_is_eq_5_81():
    n, edge, gain = N, 7, 0.3
    q, lift = ZeroPhaseFilter(*LP), Lifting(N, 1)
    r = _reference()
    law = LiftedPTypeLaw(r, lift, gain, q_filter=q, edge=edge)
    rng = np.random.default_rng(0)
    u, y = rng.standard_normal(n), rng.standard_normal(n)
    M = n - 1
    Q = q.matrix(M)
    E = np.diag(np.r_[np.zeros(edge), np.ones(M - 2 * edge), np.zeros(edge)])
    want = E @ Q @ (u[:M] + gain * (r[1:] - Q @ y[1:]))
    got = law.update(u, y)
    np.testing.assert_allclose(got[:M], want, atol=1e-13)
    assert got[M] == u[M]  # the unlearnable last sample keeps its value


def test_ililc_update_uses_the_inverse_jvp_and_matches_the_dense_oracle():
    r = _reference()
    inv = LtiStableInverse(A, B, C, N)
    law = IlilcLaw(r, inv)
    rng = np.random.default_rng(1)
    u, y = rng.standard_normal(N), 0.5 * rng.standard_normal(N)
    L = inv.jacobian(y[1:])  # eq. 4.19, dense oracle
    want = u[:-1] + L @ (r[1:] - y[1:])
    got = law.update(u, y)[:-1]
    assert np.linalg.norm(got - want) <= 1e-9 * np.linalg.norm(want)


def test_gradient_update_uses_the_model_vjp_and_matches_the_dense_oracle():
    r, model = _reference(), _model()
    law = GradientLaw(r, model, gamma=0.1)
    rng = np.random.default_rng(2)
    u, y = rng.standard_normal(N), rng.standard_normal(N)
    want = u[:-1] + 0.1 * model.jacobian(u[:-1]).T @ (r[1:] - y[1:])  # eq. 4.47
    got = law.update(u, y)[:-1]
    assert np.linalg.norm(got - want) <= 1e-9 * np.linalg.norm(want)
    with pytest.raises(LawError, match="gamma"):
        GradientLaw(r, model, gamma=-1.0)


def test_newton_solvers_agree_and_condition_is_reported():
    n = 20  # short enough that the NMP Jacobian (cond ~ 1.985^n) is well invertible in double precision
    r, model = _reference(n), _model(n)
    rng = np.random.default_rng(3)
    u, y = rng.standard_normal(n), rng.standard_normal(n)
    a, b = NewtonLaw(r, model), NewtonLaw(r, model, solver="triangular")
    ua, ub = a.update(u, y), b.update(u, y)
    np.testing.assert_allclose(ua, ub, rtol=1e-6)
    J = model.jacobian(u[:-1])
    np.testing.assert_allclose(J @ (ua[:-1] - u[:-1]), r[1:] - y[1:], atol=1e-6)  # eq. 3.15
    assert a.last_condition == pytest.approx(np.linalg.cond(J), rel=1e-6)


def test_stable_inversion_law_is_constant_and_exact_on_the_model():
    r = _reference()
    law = StableInversionLaw(r, LtiStableInverse(A, B, C, N))
    u0 = law.initial_input()
    y = np.r_[0.0, lifted_matrix(N) @ u0[:-1]]
    assert np.max(np.abs(y - r)) < 1.9853 ** -(N // 6)  # only the pre-actuation cut at k = 0 (lead zeros)
    np.testing.assert_array_equal(law.update(u0, y + 1.0), u0)


def test_prior_art_law_is_eq_A2():
    r = _reference()
    law = PriorArtLaw(r, gain=-0.5, gamma1=1.0, gamma0=-1.0)
    rng = np.random.default_rng(4)
    u, y = rng.standard_normal(N), rng.standard_normal(N)
    e = r - y
    want = u.copy()
    want[:-1] += -0.5 * (e[1:] - e[:-1])
    np.testing.assert_allclose(law.update(u, y), want, atol=1e-15)


def test_state_round_trip_through_persistence(tmp_path):
    r = _reference()
    law = IlilcLaw(r, LtiStableInverse(A, B, C, N))
    u = law.initial_input()
    for _ in range(3):
        y = np.r_[0.0, 1.05 * lifted_matrix(N) @ u[:-1]]
        u = law.update(u, y)
    save_state(tmp_path / "s.npz", law.get_state())
    fresh = IlilcLaw(r, LtiStableInverse(A, B, C, N))
    fresh.set_state(load_state(tmp_path / "s.npz"))
    assert fresh.get_state() == law.get_state() and fresh.trial == 3
    with pytest.raises(LawError, match="not 'ililc'"):
        fresh.set_state({"law": "gradient", "trial": 1})


def test_bad_input_leaves_state_unchanged():
    r = _reference()
    law = IlilcLaw(r, LtiStableInverse(A, B, C, N))
    u = law.initial_input()
    y = np.zeros(N)
    y[10] = np.nan
    with pytest.raises(LawError, match="non-finite"):
        law.update(u, y)
    with pytest.raises(LawError, match="samples"):
        law.update(u, np.zeros(N - 1))
    assert law.trial == 0
    newton = NewtonLaw(r, _model())  # N = 120: the NMP Jacobian overflows the inverse
    before = newton.get_state()
    try:
        out = newton.update(u, np.zeros(N))
        assert np.all(np.isfinite(out))  # either a finite (huge) result ...
    except LawError as exc:  # ... or a refusal naming the cause; never a NaN
        assert "non-finite" in str(exc)
        assert newton.get_state() == before
    with pytest.raises(LawError, match="trial length"):
        IlilcLaw(r[:-1], LtiStableInverse(A, B, C, N))
