"""Closed-form hybrid representation (Spiegel Thm 3.1, eq. 3.4-3.6, 5.2-5.5)."""

import casadi as ca
import numpy as np
import pytest

from ilc_core.hybrid import closed_form, heaviside, logical_state, pwa_matrix, selector


def _num(expr_fn, *vals):
    syms = [ca.MX.sym(f"a{i}", np.size(v)) for i, v in enumerate(vals)]
    return np.asarray(ca.Function("f", syms, [expr_fn(*syms)])(*vals)).ravel()


def test_heaviside_is_one_at_zero_and_has_zero_derivative():
    # A14: H(0) = 1, unlike casadi.heaviside (0.5 at 0)
    assert _num(heaviside, -1e-300)[0] == 0.0
    assert _num(heaviside, 0.0)[0] == 1.0
    assert _num(heaviside, 2.0)[0] == 1.0
    assert float(ca.heaviside(0.0)) == 0.5
    x = ca.MX.sym("x")
    dH = ca.Function("d", [x], [ca.jacobian(heaviside(x), x)])
    for v in (-1.0, 0.0, 1.0):
        assert float(dH(v)) == 0.0


def test_selector_matches_signatures_and_is_exclusive():
    sigs = {1: [[1, 1]], 2: [[1, 0], [0, 1]]}  # Ch. 5 eq. 5.75
    for delta in ([1, 1], [1, 0], [0, 1], [0, 0]):
        k1 = _num(lambda d: selector(d, sigs[1]), np.array(delta, float))[0]
        k2 = _num(lambda d: selector(d, sigs[2]), np.array(delta, float))[0]
        assert k1 == float(delta == [1, 1])
        assert k2 == float(delta in ([1, 0], [0, 1]))
    with pytest.raises(ValueError, match="signature"):
        selector(ca.MX.sym("d", 2), [[1, 0, 1]])


def test_closed_form_equals_piecewise_definition_including_the_boundary():
    # y <= 0 -> kappa1 branch (eq. 3.20: P = [-1 0 0], beta = 0, delta = H(-y))
    pieces = [lambda x, u: 1.0 * x[0] ** 3 + u, lambda x, u: 4.0 * x[0] ** 3 + u]
    f = closed_form(pieces, P=[[-1.0, 0.0, 0.0]], beta=[0.0], locations=[[[1]], [[0]]],
                    switching_argument=lambda x, u: ca.vertcat(x, u))
    rng = np.random.default_rng(0)
    for y in [*rng.standard_normal(20), 0.0]:
        x = np.array([y, 0.3])
        got = _num(lambda xs, us: f(xs, us), x, 0.7)[0]
        want = (1.0 if y <= 0 else 4.0) * y**3 + 0.7
        assert got == pytest.approx(want, rel=1e-14, abs=1e-14)


def test_pwa_matrix_and_the_non_uniqueness_counter_example():
    # Eq. 5.31 with the signatures corrected per A36: Delta1 = {1}, Delta2 = {0}.
    A = [np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0, 2.0], [0.0, 0.0]])]
    B, C = np.array([0.0, 1.0]), np.array([1.0, 0.0])

    def y_after_two_steps(u0):
        x = np.zeros(2)
        for u in (u0, 0.0):
            delta = _num(lambda xs: logical_state([[0.0, 1.0]], [1.5], xs), x)
            Ak = _num(lambda d: pwa_matrix(A, d, [[[1]], [[0]]]), delta).reshape(2, 2)
            x = Ak @ x + B * u
        return C @ x

    assert y_after_two_steps(2.0) == pytest.approx(2.0)
    assert y_after_two_steps(1.0) == pytest.approx(2.0)  # two inputs, one output: mu_g = 2 inverse not unique
