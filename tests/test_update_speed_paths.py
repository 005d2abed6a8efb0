"""The fast paths of the learner updates (issue 15) give the numbers of the plain paths.

- CasADi lifted maps compiled to C (ilc_core.nonlinear.compiled) against the virtual machine;
  the fallback when compilation is off or fails; the disk cache.
- PWA recursions: one compiled C loop (else blocked numpy runs), one run across locations with equal
  blocks, the compiled closed-form model simulation, and the Thm 5.3 locations
  from the forward pass only, against a literal step-by-step recursion of eq. 5.59-5.61.
"""

import numpy as np
import pytest

from ilc_core.inversion.pwa import PWAStableInverse
from ilc_core.laws.ililc import IlilcLaw
from ilc_core.nonlinear import compiled as comp
from sim_plants.cart_pendulum.setup import CartPendulumSetup, rest_to_rest
from sim_plants.printhead.models import control_model
from sim_plants.printhead.rates import downsample
from sim_plants.printhead.setup import PrintheadSetup

needs_cc = pytest.mark.skipif(comp.compiler() is None, reason="no C compiler")


def _cart_inverse(n=601):
    r = np.resize(rest_to_rest(400, 40, 100, 60, 0.3), n)
    return r, CartPendulumSetup().inverse(r)


def _cart_point(r):
    y_l = r[2:] + 1e-4 * np.random.default_rng(0).standard_normal(r.size - 2)
    return y_l, r[2:] - y_l


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@needs_cc
def test_compiled_cart_pendulum_inverse_equals_the_virtual_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path))
    r, fast = _cart_inverse()
    y_l, v = _cart_point(r)
    monkeypatch.setenv("ILC_COMPILE", "0")
    _, plain = _cart_inverse()
    want_u, want_jv = plain.value(y_l), plain.jvp(y_l, v)
    assert plain.backends == {"value_g": "sx", "jvp_g": "sx"}
    monkeypatch.delenv("ILC_COMPILE")
    got_u, got_jv = fast.value(y_l), fast.jvp(y_l, v)
    assert fast.backends == {"value_g": "compiled", "jvp_g": "compiled"}
    assert _rel(got_u, want_u) <= 1e-12 and _rel(got_jv, want_jv) <= 1e-12
    # the ILILC update through the compiled JVP equals the one through the virtual machine
    u = np.zeros(r.size)
    y = np.r_[r[:2], y_l]
    assert _rel(IlilcLaw(r, fast).update(u, y), IlilcLaw(r, plain).update(u, y)) <= 1e-12


@needs_cc
def test_compiled_library_is_cached_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path))
    r, first = _cart_inverse()
    y_l, v = _cart_point(r)
    first.jvp(y_l, v)
    libs = sorted((tmp_path / "learner").glob("*.so"))
    assert len(libs) == 1 and libs[0].name.startswith("jvp_g-")
    stamp = libs[0].stat().st_mtime_ns
    _, second = _cart_inverse()
    np.testing.assert_array_equal(second.jvp(y_l, v), first.jvp(y_l, v))
    assert sorted((tmp_path / "learner").glob("*.so")) == libs  # loaded, not rebuilt
    assert libs[0].stat().st_mtime_ns == stamp


def test_a_failing_compiler_falls_back_to_the_virtual_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "false")  # found, but every compilation fails
    r, inv = _cart_inverse()
    y_l, v = _cart_point(r)
    jv = inv.jvp(y_l, v)
    assert inv.backends["jvp_g"] == "sx" and not list(tmp_path.glob("**/*.so"))
    monkeypatch.setenv("ILC_COMPILE", "0")
    assert comp.compiler() is None
    _, plain = _cart_inverse()
    np.testing.assert_array_equal(plain.jvp(y_l, v), jv)


@pytest.fixture(scope="module")
def printhead_switching():
    """Control-rate reference, inverse and a measured output whose inverse switches location."""
    setup = PrintheadSetup()
    r = setup.default_reference()
    truth, law = setup.truth(r, seed=0), setup.make_law("ililc", r)
    res = truth.run_trial(law.initial_input())  # feedback only: large errors, the PD gain switches
    r_slow = downsample(r, 2)
    inverse = PWAStableInverse(control_model(r_slow))
    return inverse, downsample(res.output, 2)[1:]


def _literal_jvp(inv, q, v):
    """d u of eq. 5.59-5.61 / 5.79 stepped one sample at a time with each location's own blocks."""
    K, s = inv.size, inv.n_s
    xs, xu = np.zeros((K, s)), np.zeros((K, inv.Au.shape[1]))
    for k in range(K - 1):
        xs[k + 1] = inv.As[q[k]] @ xs[k] + inv.Bs[q[k]] * v[k]
    k_end = K - 1 if inv.terminal == "last" else K
    nxt = np.zeros(inv.Au.shape[1])
    for k in range(k_end - 1, -1, -1):
        nxt = inv.Au_inv[q[k]] @ (nxt - inv.Bu[q[k]] * v[k])
        xu[k] = nxt
    return np.einsum("kn,kn->k", inv.Ct[q], np.hstack([xs, xu])) + inv.explicit.Dbar[q] * v


def test_pwa_inverse_jvp_equals_the_literal_switched_recursion(printhead_switching):
    inv, y = printhead_switching
    q = inv.trajectories(y)[2]
    assert np.count_nonzero(np.diff(q)) >= 2  # the sequence really switches
    assert inv._fwd.representative.tolist() == [0, 0]  # equal blocks: one run across the switches
    v = np.random.default_rng(1).standard_normal(y.size)
    np.testing.assert_array_equal(inv._locations(y), q)  # forward pass only, same locations
    assert _rel(inv.jvp(y, v), _literal_jvp(inv, q, v)) <= 1e-9


def test_pwa_simulation_compiled_and_in_the_virtual_machine_agree(monkeypatch, tmp_path):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path))
    r = downsample(PrintheadSetup().default_reference(), 2)
    u = 3.0 * np.random.default_rng(4).standard_normal(r.size - 1)
    x, y, q = control_model(r).simulate(u)  # compiled where a compiler is found (K = 999 >= COMPILE_FROM)
    monkeypatch.setenv("ILC_COMPILE", "0")
    x0, y0, q0 = control_model(r).simulate(u)
    np.testing.assert_array_equal(q, q0)
    assert np.count_nonzero(np.diff(q)) >= 2
    assert _rel(x, x0) <= 1e-12 and _rel(y, y0) <= 1e-12


def test_buffered_call_names_a_wrongly_sized_input():
    import casadi as ca

    x = ca.SX.sym("x", 3)
    f = comp.BufferedFunction(ca.Function("twice", [x], [2 * x]))
    np.testing.assert_array_equal(f(np.arange(3.0))[0], [0.0, 2.0, 4.0])
    with pytest.raises(ValueError, match="twice: input 0 has 2 entries, expected 3"):
        f(np.zeros(2))


@pytest.mark.parametrize("m", [None, 3])
def test_compiled_switched_scan_equals_the_blocked_numpy_runs(monkeypatch, m):
    from ilc_core.inversion.pwa import _SwitchedScanner
    from ilc_core.inversion.scan import switched_scan

    rng = np.random.default_rng(6)
    A = rng.standard_normal((3, 4, 4))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)), axis=1)[:, None, None]
    K = 700
    q = np.resize(np.repeat(rng.integers(0, 3, 40), rng.integers(1, 70, 40)), K)  # runs shorter and longer than a block
    g = rng.standard_normal((K, 4) if m is None else (K, 4, m))
    x0 = rng.standard_normal(4 if m is None else (4, m))
    fast = _SwitchedScanner(A).run(q, g, x0)  # one compiled C loop where a compiler is found
    monkeypatch.setenv("ILC_COMPILE", "0")
    assert switched_scan(A, q, g, x0) is None
    plain = _SwitchedScanner(A).run(q, g, x0)  # blocked numpy, run by run
    step = [x0]
    for k in range(K):
        step.append(np.einsum("ab,b...->a...", A[q[k]], step[-1]) + g[k])
    step = np.array(step)
    assert _rel(plain, step) <= 1e-12 and _rel(fast, step) <= 1e-12
