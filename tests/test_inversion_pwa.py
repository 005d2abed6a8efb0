"""PWA explicit and stable inversion (Spiegel Cor. 5.2.1, Thm 5.3, Thm 5.4; extraction §2.6-2.7, §3.5).

The printhead control model uses the surrogate reference of sim_plants/printhead/params.yaml
(the dissertation's Fig. 5.4 has no formula); the dissertation's inverse check is 1e-7 NRMSE
on its own reference, accepted here as < 1e-6 (extraction A38).
"""

import numpy as np
import pytest
from scipy.signal import place_poles, zpk2ss

from ilc_core.inversion.pwa import (
    PWAExplicitInverse,
    PWAInverseError,
    PWALiftedModel,
    PWAModel,
    PWAStableInverse,
    decoupling_transform,
    lti_scan,
)
from sim_plants.printhead.models import control_model
from sim_plants.printhead.rates import downsample
from sim_plants.printhead.setup import PrintheadSetup


@pytest.fixture(scope="module")
def printhead():
    r = downsample(PrintheadSetup().default_reference(), 2)
    model = control_model(r)
    return r, model, PWAStableInverse(model), PWALiftedModel(model)


def test_lti_scan_matches_stepwise_recursion():
    rng = np.random.default_rng(4)
    A = rng.standard_normal((5, 5))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    for shape in ((1000, 5), (77, 5, 3), (10, 5)):
        g = rng.standard_normal(shape)
        x0 = rng.standard_normal(shape[1:])
        ref = [x0]
        for k in range(shape[0]):
            ref.append(A @ ref[-1] + g[k])
        np.testing.assert_allclose(lti_scan(A, g, x0), np.array(ref), rtol=0, atol=1e-11)


def test_inverse_spectrum_matches_extraction(printhead):
    _, model, inv, _ = printhead
    explicit = inv.explicit
    eig = np.sort_complex(np.linalg.eigvals(explicit.Abar[0]))
    expected = np.sort_complex(np.array([-33.1, -2.21, 0, 0, 0.16, 0.655 + 0.26641j, 0.655 - 0.26641j]))
    np.testing.assert_allclose(eig, expected, atol=1e-4)   # extraction §3.5 check 2 (zeros of the control model)
    np.testing.assert_allclose(explicit.Abar[0], explicit.Abar[1], atol=1e-9)  # location-independent Abar
    assert inv.n_s == 5 and np.max(np.abs(inv.Pu)) < 1e-9                   # A5.10a holds


def test_stable_inverse_inverts_noise_free_control_model(printhead):
    r, model, inv, lifted = printhead
    for terminal in ("last", "beyond"):
        inverse = PWAStableInverse(model, terminal=terminal)
        u = inverse.value(r[1:])
        e = r[1:] - lifted.value(u)
        assert np.sqrt(np.mean(e**2)) / np.max(np.abs(r)) < 1e-6
        assert np.max(np.abs(u)) < 10.0  # bounded [V]


def test_conventional_inverse_blows_up(printhead):
    r, model, inv, _ = printhead
    with np.errstate(all="ignore"):
        u = PWAExplicitInverse(model).conventional(r[1:])
    assert not np.all(np.isfinite(u)) or np.max(np.abs(u)) > 1e100   # NMP zero -33.1: |u| ~ 33^k


def test_jvp_agrees_with_dense_jacobian_and_finite_differences(printhead):
    r, _, inv, lifted = printhead
    rng = np.random.default_rng(0)
    y = lifted.value(np.zeros(inv.size)) + 1e-4 * rng.standard_normal(inv.size)
    v = rng.standard_normal(inv.size) * 1e-4
    J = inv.jacobian(y)
    jv = inv.jvp(y, v)
    assert np.linalg.norm(J @ v - jv) <= 1e-9 * np.linalg.norm(jv)
    fd = (inv.value(y + 1e-3 * v) - inv.value(y - 1e-3 * v)) / 2e-3   # affine between switches
    assert np.linalg.norm(fd - jv) <= 1e-6 * np.linalg.norm(jv)
    u = inv.value(r[1:])
    Jm = lifted.jacobian(u)
    assert np.linalg.norm(Jm @ v - lifted.jvp(u, v)) <= 1e-9 * np.linalg.norm(Jm @ v)
    assert np.linalg.norm(Jm.T @ v - lifted.vjp(u, v)) <= 1e-9 * np.linalg.norm(Jm.T @ v)


def test_model_simulation_matches_stepwise_switching(printhead):
    _, model, _, _ = printhead
    u = 3.0 * np.random.default_rng(2).standard_normal(model.steps)
    x, y, q = model.simulate(u)
    xr = np.zeros_like(x)
    for k in range(model.steps):
        qk = model.location(xr[k])
        assert qk == q[k]
        xr[k + 1] = model.A[qk] @ xr[k] + model.B[qk] * u[k] + model.F[qk, k]
    np.testing.assert_allclose(x, xr, rtol=0, atol=1e-10 * np.max(np.abs(xr)))
    assert set(np.unique(q)) == {0, 1}


# --- a small model whose switching depends on the unstable mode (Thm 5.4) -----------------------

def _unstable_switching_model(steps=300, perturb_location_2=False):
    A0, B, C, _ = zpk2ss([0.5, 2.0], [0.3, 0.4, -0.2], 1.0)
    A0, B, C = A0.real, B.ravel(), C.ravel()
    A2 = A0 + np.outer(B, [0.05, -0.02, 0.01]) if not perturb_location_2 else A0 + 0.05 * np.ones((3, 3))
    explicit = PWAExplicitInverse(PWAModel(np.array([A0, A0]), np.array([B, B]), C, np.zeros((2, steps, 3)),
                                           np.zeros((1, 3)), np.zeros(1), (((0,),), ((1,),))))
    T, n_s = decoupling_transform(explicit.Abar[0])
    P = np.linalg.inv(T)[n_s:]                       # switch on the unstable mode coordinate
    return PWAModel(np.array([A0, A2]), np.array([B, B]), C, np.zeros((2, steps, 3)), P, np.array([0.02]),
                    (((0,),), ((1,),)))


def test_theorem_5_4_location_search_round_trip():
    model = _unstable_switching_model()
    k = np.arange(1, model.steps + 1)
    y = np.exp(-0.5 * ((k - 150) / 15.0) ** 2)
    with pytest.raises(PWAInverseError, match="A5.10a"):
        PWAStableInverse(model, switching="stable")
    inv = PWAStableInverse(model, switching="unstable")
    xs, xu, q = inv.trajectories(y)
    assert set(np.unique(q)) == {0, 1}
    y_hat = PWALiftedModel(model).value(inv.value(y))
    assert np.max(np.abs(y_hat - y)[20:-20]) < 1e-8


def test_assumption_failures_are_named(printhead):
    r, model, _, _ = printhead
    with pytest.raises(PWAInverseError, match="A5.9"):
        PWAStableInverse(_unstable_switching_model(perturb_location_2=True), switching="unstable")
    with pytest.raises(PWAInverseError, match="A5.10b"):  # the printhead switches on stable modes only
        PWAStableInverse(model, switching="unstable")
    bad = PWAModel(model.A, model.B, np.eye(7)[6], model.F, model.P, model.beta, model.signatures)  # C B = 0
    with pytest.raises(PWAInverseError, match="relative degree"):
        PWAStableInverse(bad)
    moving_end = control_model(np.r_[r[:-50], np.full(50, 0.1)])
    with pytest.raises(PWAInverseError, match="A5.8"):
        PWAStableInverse(moving_end)
    with pytest.raises(PWAInverseError, match="unit circle"):
        decoupling_transform(np.diag([0.5, 1.0, 3.0]))
    with pytest.raises(PWAInverseError, match="belongs to no location"):
        PWAModel(model.A, model.B, model.C, model.F, model.P, model.beta, (((1, 1),), ((1, 0),))).simulate(
            np.full(model.steps, -50.0))  # drives e_{k-1} > e_switch: signature (0, 1) left out
    with pytest.raises(PWAInverseError, match="not finite"):
        PWAModel(model.A * np.nan, model.B, model.C, model.F, model.P, model.beta, model.signatures)


def _location_dependent_model(steps=300):
    """Inverse blocks that differ per location, switching on a stable mode (Thm 5.3, stepwise path).

    Built in decoupled coordinates: Abar_q = T diag(0, a_q, b_q) T^-1 with C = e_1^T T^-1 (so that
    C Abar_q = 0 as Cor. 5.2.1 requires) and A_q = Abar_q + B k_q^T (the same inverse dynamics).
    """
    T = np.array([[1.0, 0.3, -0.2], [0.1, 1.0, 0.4], [0.2, -0.1, 1.0]])
    Ti = np.linalg.inv(T)
    C, B = Ti[0], np.array([1.0, 0.5, -0.3])
    A = []
    for a, b, poles in ((0.5, 2.0, [0.2, 0.3, 0.4]), (0.7, 3.0, [0.1, -0.3, 0.5])):
        Abar = T @ np.diag([0.0, a, b]) @ Ti
        A.append(Abar - np.outer(B, place_poles(Abar, B[:, None], poles).gain_matrix))   # stable forward model
    A = np.array(A)
    P = Ti[1:2]                                          # the stable mode a_q
    return PWAModel(A, np.array([B, B]), C, np.zeros((2, steps, 3)), P, np.array([0.3]), (((0,),), ((1,),)))


def test_theorem_5_3_with_location_dependent_blocks():
    model = _location_dependent_model()
    inv = PWAStableInverse(model)
    assert not inv.location_independent
    k = np.arange(1, model.steps + 1)
    y = 2.0 * np.exp(-0.5 * ((k - 150) / 12.0) ** 2)
    xs, xu, q = inv.trajectories(y)
    assert set(np.unique(q)) == {0, 1}
    u = inv.value(y)
    lifted = PWALiftedModel(model)
    y_hat = lifted.value(u)
    assert np.max(np.abs(y_hat - y)[:-20]) < 1e-9 * np.max(np.abs(y))
    v = np.random.default_rng(3).standard_normal(y.size)
    J = inv.jacobian(y)
    assert np.linalg.norm(J @ v - inv.jvp(y, v)) <= 1e-9 * np.linalg.norm(J @ v)
    # away from switching instants, the inverse Jacobian inverts the model Jacobian (interior block)
    Jm = lifted.jacobian(u)
    np.testing.assert_allclose((J @ Jm)[50:-50, 50:-50], np.eye(y.size)[50:-50, 50:-50], atol=1e-8)


def test_jacobian_matches_closed_form_of_the_extraction():
    """Extraction §2.7 [Derived]: du_k/dy_{j+1} = Cbar_q(k) T [[j<=k-1] As^(k-1-j) Bs ; -[k<=j<=M-2] Au^-(j-k+1) Bu]
    + Dbar [j=k], built here with explicit matrix powers (independent of the recursions)."""
    from sim_plants.printhead.reference import rest_to_rest

    r = downsample(rest_to_rest(401, 0.001, 0.06, 0.1, 0.04, 0.05), 2)   # short trial: M = 200
    inv = PWAStableInverse(control_model(r))
    y = r[1:] + 3e-3 * np.sin(np.arange(r.size - 1) / 7.0)   # errors beyond 2 mm: both locations
    q = inv.trajectories(y)[2]
    assert set(np.unique(q)) == {0, 1}
    M, s = inv.size, inv.n_s
    As, Bs, Aui, Bu = inv.As[0], inv.Bs[0], inv.Au_inv[0], inv.Bu[0]
    pow_s = [np.eye(s)]
    pow_u = [np.eye(Aui.shape[0])]
    for _ in range(M):
        pow_s.append(As @ pow_s[-1])
        pow_u.append(Aui @ pow_u[-1])
    J = np.zeros((M, M))
    for k in range(M):
        for j in range(M):
            col = np.zeros(inv.model.n_states)
            if j <= k - 1:
                col[:s] = pow_s[k - 1 - j] @ Bs
            if k <= j <= M - 2:
                col[s:] = -pow_u[j - k + 1] @ Bu
            J[k, j] = inv.Ct[q[k]] @ col + (inv.explicit.Dbar[q[k]] if j == k else 0.0)
    assert np.linalg.norm(inv.jacobian(y) - J) <= 1e-9 * np.linalg.norm(J)


def test_printhead_model_equals_its_casadi_closed_form(printhead):
    """Thm 3.1 / eq. 5.2-5.5: the printhead control model written as one CasADi function with
    selectors (ilc_core.hybrid, H(0) = 1) steps exactly like PWAModel, on both locations and on
    the switching boundary itself."""
    import casadi as ca

    from ilc_core.hybrid import logical_state, pwa_matrix

    _, model, _, _ = printhead
    n, nq = model.n_states, model.n_locations
    x, u, f = ca.SX.sym("x", n), ca.SX.sym("u"), ca.SX.sym("f", nq * n)
    delta = logical_state(model.P, model.beta, x)
    sigs = [list(map(list, s)) for s in model.signatures]
    M = pwa_matrix([ca.horzcat(ca.DM(model.A[q]), ca.DM(model.B[q]), f[q * n:(q + 1) * n])
                    for q in range(nq)], delta, sigs)
    step = ca.Function("step", [x, u, f], [ca.mtimes(M[:, :n], x) + M[:, n] * u + M[:, n + 1]])
    rng = np.random.default_rng(5)
    uu = 3.0 * rng.standard_normal(model.steps)
    xs, _, q = model.simulate(uu)
    boundary = 0
    for k in range(200):
        xk = xs[k]
        got = np.asarray(step(xk, uu[k], model.F[:, k].ravel())).ravel()
        np.testing.assert_allclose(got, xs[k + 1], rtol=1e-12, atol=1e-15)
        # the same state moved onto a switching hyperplane: H(0) = 1 on both sides' definitions
        row = int(rng.integers(model.P.shape[0]))
        pr = model.P[row]
        on = xk + pr * (model.beta[row] - pr @ xk) / (pr @ pr)
        if abs(pr @ on - model.beta[row]) == 0.0:
            boundary += 1
            qb = model.location(on)
            want = model.A[qb] @ on + model.B[qb] * uu[k] + model.F[qb, k]
            got = np.asarray(step(on, uu[k], model.F[:, k].ravel())).ravel()
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    assert set(np.unique(q[:200])) == {0, 1} and boundary > 0
