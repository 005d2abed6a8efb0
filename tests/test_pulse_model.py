"""Inkjet channel model (Khalate et al., eq. 2-7) and the pure parts of ilc_core.pulse.

Numbers are the extraction's (khalate-robust-pulse-design.md, 1.2 and 1.4); the surrogate reference
(4.2) stands in for the paper's unavailable y_ref. No SDP is solved here (see test_pulse_design.py).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from scipy.signal import lfilter, ss2tf
from scipy.spatial import ConvexHull, Delaunay

from ilc_core.pulse import cache
from ilc_core.pulse.era import era, pulse_response
from ilc_core.pulse.grid import polytope_grid
from ilc_core.pulse.h2 import generator_costs, h2_norm_sq, sample_costs, waveform_costs
from ilc_core.pulse.model import observer_canonical
from ilc_core.pulse.request import PulseRequest, design_pulse
from ilc_core.pulse.waveform import truncate
from sim_plants.inkjet import channel


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("ILC_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


# ---- channel model, extraction 1.2 -------------------------------------------------------------

def test_state_space_eq4_equals_tf_eq2():
    """ss2tf of (3)-(4) is (2); expanded coefficients as in extraction 1.2."""
    A, B, C = channel.state_space()
    num, den = ss2tf(A, B.reshape(-1, 1), C.reshape(1, -1), np.zeros((1, 1)))
    tf_num, tf_den = channel.transfer_function()
    np.testing.assert_allclose(den, tf_den, rtol=1e-12)
    np.testing.assert_allclose(num[0], tf_num, atol=1e-15)
    np.testing.assert_allclose(tf_num[1:], [0.001182, -0.00475296, 0.00524563, -0.00166914], atol=5e-9)
    np.testing.assert_allclose(tf_den, [1, -3.864, 5.67496876, -3.75360716, 0.94363411], rtol=1e-8)


def test_poles_zeros_dc_gain_norm():
    num, den = channel.transfer_function()
    poles = np.roots(den)
    mags = np.sort(np.abs(poles))
    np.testing.assert_allclose(mags, [0.984683, 0.984683, 0.986519, 0.986519], atol=2e-6)
    np.testing.assert_allclose(np.sort(np.roots(num[1:]).real), [0.57462, 1.00764, 2.43886], atol=1e-5)
    wn, zeta = channel.modal(channel.COEF["a1"], channel.COEF["a2"])
    assert wn / (2 * np.pi) == pytest.approx(80.694e3, rel=2e-5)
    assert zeta == pytest.approx(0.12178, rel=1e-4)
    assert np.polyval(num, 1.0) / np.polyval(den, 1.0) == pytest.approx(5.5546e-3, rel=1e-4)
    A, B, C = channel.state_space()
    assert h2_norm_sq(A, B, C) == pytest.approx(9.6065e-3, rel=1e-4)
    w = np.linspace(0, np.pi, 20001)
    peak = np.max(np.abs(np.polyval(num, np.exp(1j * w)) / np.polyval(den, np.exp(1j * w))))
    assert peak == pytest.approx(0.657, abs=5e-4)


def test_impulse_response():
    num, den = channel.transfer_function()
    h = lfilter(num, den, np.r_[1.0, np.zeros(12)])
    expected = [0, 0.001182, -0.000186, -0.002180, -0.004601, -0.007221, -0.009798, -0.012093, -0.013889,
                -0.015001, -0.015295, -0.014687, -0.013157]
    np.testing.assert_allclose(h, expected, atol=6e-7)


# ---- polytope, extraction 1.4 --------------------------------------------------------------------

def test_vertex_table_and_rule():
    """Vertex modal data of the table in 1.4, and the inferred rule (+-8 % wn, x0.6/x1.2 zeta).

    The extraction states the rule reproduces the printed Delta_i to 3e-4 (%-units); with a1 = -1.9538 the
    largest deviation is 3.5e-4 (Delta_2^(1): 0.40275 vs 0.4031), hence 4e-4 here."""
    fn = [74.252, 87.136, 74.253, 87.139]
    zeta = [0.07305, 0.07307, 0.14611, 0.14615]
    for d, f, z in zip(channel.vertices(), fn, zeta):
        wn, zz = channel.modal(*channel.mode1(d))
        assert wn / (2e3 * np.pi) == pytest.approx(f, abs=2e-3)
        assert zz == pytest.approx(z, abs=2e-5)
    np.testing.assert_allclose(channel.rule_vertices() * 100, channel.vertices() * 100, atol=4e-4)


def test_rule_models_just_outside_the_printed_hull():
    """The vertex rule (wn x [0.92, 1.08], zeta x [0.6, 1.2], 401 x 401 models) maps the rectangle to a slightly
    curved quadrilateral: 1,699 of its 160,801 models lie outside the printed hull, by at most 3.8e-3 %-units
    (the farthest on the zeta x 1.2 edge Delta_3-Delta_4, whose models bulge outwards). So the printed polytope
    certifies the rule's models only up to that margin (issue 12; docs/pulse.md)."""
    points = channel.rule_vertices(np.linspace(0.92, 1.08, 401), np.linspace(0.6, 1.2, 401)) * 100
    hull = ConvexHull(channel.vertices() * 100)
    distance = np.max(points @ hull.equations[:, :2].T + hull.equations[:, 2], axis=1)  # > 0: outside
    assert points.shape[0] == 160801 and np.sum(distance > 0) == 1699
    assert 3.7e-3 < distance.max() <= 3.8e-3
    edge = [set(e) for e in hull.simplices].index({2, 3})  # Delta_3 - Delta_4, the zeta x 1.2 edge
    farthest = np.argmax(distance)
    assert np.argmax(points[farthest] @ hull.equations[:, :2].T + hull.equations[:, 2]) == edge
    assert farthest // 401 == 400  # the last damping factor, 1.2


def test_hull_contains_nominal_and_area():
    v = channel.vertices()
    assert Delaunay(v).find_simplex(np.zeros(2)) >= 0
    assert ConvexHull(v).volume == pytest.approx(4.799e-5, rel=1e-3)


def test_grid_masked_to_hull_with_vertices_first():
    vnum, vden = channel.vertex_models(channel.vertices())
    grid = polytope_grid(vnum, vden, 101)
    assert grid.kind == "masked-box" and grid.n_vertices == 4
    np.testing.assert_array_equal(grid.coefficients[:4], np.hstack([vnum, vden]))
    # every grid model is a convex combination of the vertices: its a1, a2 lie in the printed hull
    a1, a2 = channel.COEF["a1"], channel.COEF["a2"]
    den = grid.coefficients[:, 5:]
    # (q^2 + a1 q + a2)(q^2 + a3 q + a4): q^3 coefficient = a1 + a3, q^0 = a2 a4
    d1 = (den[:, 1] - channel.COEF["a3"]) / a1 - 1
    d2 = den[:, 4] / (channel.COEF["a4"] * a2) - 1
    assert np.all(Delaunay(channel.vertices()).find_simplex(np.column_stack([d1, d2]), tol=1e-9) >= 0)
    assert grid.size > 101 * 101 // 3  # the hull covers about half the bounding box


# ---- H2 norms, ERA, waveforms --------------------------------------------------------------------

def _models():
    deltas = np.vstack([[0.0, 0.0], channel.vertices()])
    vnum, vden = channel.vertex_models(deltas)
    A, B, C = observer_canonical(vnum, vden)
    return vnum, vden, A, B, C


def test_waveform_costs_equal_long_simulation():
    """Exact infinite-horizon cost of a finite waveform (eigen/correlation form) vs a 20000-sample simulation."""
    vnum, vden, A, B, C = _models()
    y = lfilter([0, 1.0, -0.5], [1, -1.5, 0.8], np.r_[1.0, np.zeros(399)])
    ref = era(y, 2)
    u = np.random.default_rng(3).standard_normal(300)
    costs = waveform_costs(u, (ref.A, ref.B, ref.C), A, B, C)
    y_ref = pulse_response(ref.A, ref.B, ref.C, 20000)
    for i in range(len(vnum)):
        e = lfilter(vnum[i], vden[i], np.r_[u, np.zeros(20000 - u.size)]) - y_ref
        assert costs[i] == pytest.approx(np.sum(e * e), rel=1e-8)


def test_filter_from_rest_equals_lfilter():
    """reference.filter_from_rest (the surrogate's y = H u without importing scipy.signal) is lfilter."""
    from ilc_core.pulse.reference import filter_from_rest

    num, den = channel.transfer_function(channel.vertices()[0])
    u = np.random.default_rng(11).standard_normal(500)
    np.testing.assert_allclose(filter_from_rest(num, den, u), lfilter(num, den, u), rtol=1e-9, atol=1e-12)
    # descending powers of q: a shorter numerator is padded on the left (lfilter's z^-1 coefficients are not)
    np.testing.assert_allclose(filter_from_rest([0.5, 0.2], [1.0, -0.9, 0.2], u),
                               lfilter([0.0, 0.5, 0.2], [1.0, -0.9, 0.2], u), rtol=1e-9, atol=1e-12)


def test_sample_costs_equal_long_simulation():
    """Cost against given reference samples (zero beyond them), for waveforms longer and shorter than the samples."""
    vnum, vden, A, B, C = _models()
    s = np.random.default_rng(7).standard_normal(120)
    for size in (300, 50):
        u = np.random.default_rng(size).standard_normal(size)
        costs = sample_costs(u, s, A, B, C)
        for i in range(len(vnum)):
            e = lfilter(vnum[i], vden[i], np.r_[u, np.zeros(20000 - u.size)]) - np.r_[s, np.zeros(20000 - s.size)]
            assert costs[i] == pytest.approx(np.sum(e * e), rel=1e-8)


def test_generator_costs_equal_long_simulation():
    """Batched Gramian cost of a rational filter F driving each model, vs simulation of the pulse response."""
    vnum, vden, A, B, C = _models()
    A_F, B_F, C_F, D_F = np.array([[0.9, 0.2], [-0.2, 0.85]]), np.array([1.0, 0.5]), np.array([2.0, -1.0]), 3.0
    y = lfilter([0, 1.0, -0.5], [1, -1.5, 0.8], np.r_[1.0, np.zeros(399)])
    ref = era(y, 2)
    from scipy.linalg import block_diag
    gen = (block_diag(A_F, ref.A), np.r_[B_F, ref.B], np.r_[C_F, 0, 0], D_F, np.r_[0, 0, ref.C])
    costs = generator_costs(gen, A, B, C)
    u = truncate(A_F, B_F, C_F, D_F, 5000).samples
    y_ref = pulse_response(ref.A, ref.B, ref.C, 5000)
    for i in range(len(vnum)):
        e = lfilter(vnum[i], vden[i], u) - y_ref
        assert costs[i] == pytest.approx(np.sum(e * e), rel=1e-8)


def test_truncation_tail_energy():
    """Tail energy of u(k) = c a^(k-1) b beyond K is c^2 b^2 a^(2(K-1)) / (1 - a^2)."""
    a, b, c, d, k = 0.99, 2.0, 1.5, 0.7, 300
    w = truncate(np.array([[a]]), np.array([b]), np.array([c]), d, k)
    assert w.samples[0] == d and w.samples[1] == pytest.approx(c * b) and w.samples[-1] == pytest.approx(
        c * b * a ** (k - 2))
    assert w.tail_energy == pytest.approx(c * c * b * b * a ** (2 * (k - 1)) / (1 - a * a), rel=1e-10)
    assert w.total_energy == pytest.approx(d * d + c * c * b * b / (1 - a * a), rel=1e-10)
    assert w.tail_fraction == pytest.approx(w.tail_energy / w.total_energy)


def test_era_recovers_exact_system_and_reports_surrogate_fit():
    """ERA of an exact order-3 response fits to round-off; the surrogate's order-8 fit is 7.5 % (4.2)."""
    y = lfilter([0, 1.0, -0.3, 0.1], np.poly([0.9, 0.5 + 0.4j, 0.5 - 0.4j]).real, np.r_[1.0, np.zeros(299)])
    assert era(y, 3).fit_error < 1e-9
    from ilc_core.pulse.reference import realise, surrogate_samples

    num, den = channel.transfer_function()
    recipe = channel.PARAMS["surrogate_reference"]
    samples = surrogate_samples(num, den, recipe)
    assert np.sum(samples ** 2) == pytest.approx(187.79, rel=1e-4)
    assert np.argmax(samples) == 42 and samples.max() == pytest.approx(2.83, abs=5e-3)
    ref = realise(samples, 8, 120, True)
    assert ref.fit_error == pytest.approx(0.075, abs=1e-3)
    assert ref.norm_sq == pytest.approx(186.16, rel=1e-4)
    assert np.max(np.abs(np.linalg.eigvals(ref.A))) == pytest.approx(0.9760, abs=1e-4)


# ---- bad requests --------------------------------------------------------------------------------

NOM_NUM, NOM_DEN = (c.tolist() for c in channel.transfer_function())


@pytest.mark.parametrize("fields, reason", [
    ({"method": "lqr"}, "unknown method"),
    ({"plant_preset": "nope"}, "unknown plant preset"),
    ({"plant_preset": ""}, "no channel model"),
    ({"plant_preset": "", "numerator": [0.0, 1.0, 0.5], "denominator": [1.0, -2.1, 1.2]}, "not Schur stable"),
    ({"plant_preset": "", "numerator": NOM_NUM, "denominator": [2.0, -3.864, 5.67, -3.75, 0.94]}, "monic"),
    ({"plant_preset": "", "numerator": NOM_NUM, "denominator": NOM_DEN}, "sample_time is required"),
    ({"reference": [0.0] * 40}, "identically zero"),
    ({"reference": [0.0, 1.0, float("nan")] + [0.0] * 30}, "non-finite"),
    ({"reference": [0.0, 1.0, 0.5]}, "needs >= 19"),
    ({"voltage_limit": -1.0}, "voltage_limit"),
    ({"pulse_length": -5}, "pulse_length"),
    ({"reference_order": 99}, "reference_order"),
    ({"vertex_numerators": [NOM_NUM] * 2,
      "vertex_denominators": [channel.transfer_function((0.005, 0.01))[1].tolist(),
                              channel.transfer_function((0.004, 0.011))[1].tolist()]}, "do not contain the nominal"),
    ({"vertex_numerators": [NOM_NUM], "vertex_denominators": [[1.0, -2.1, 1.2, 0.0, 0.0]]}, "vertex 0"),
])
def test_bad_requests_fail_with_specific_reason(fields, reason, cache_dir):
    req = PulseRequest(**{"method": "nominal", "plant_preset": "khalate2012", **fields})
    resp = design_pulse(req)
    assert resp["success"] is False
    assert reason in resp["message"], resp["message"]
    assert resp["waveform"] == []


def test_unstable_reference_realisation_is_rejected(cache_dir):
    """A growing y_ref gives a non-Schur ERA realisation: rejected before any SDP."""
    y = 0.01 * 1.02 ** np.arange(200)
    y[0] = 0.0
    resp = design_pulse(PulseRequest(method="nominal", plant_preset="khalate2012", reference=y.tolist(),
                                     reference_order=1))
    assert resp["success"] is False and "not Schur stable" in resp["message"]


# ---- cache ---------------------------------------------------------------------------------------

def _fake_response(tag: str, size: int = 20000) -> dict:
    return {"success": True, "message": tag, "waveform": [float(i) for i in range(size)], "sample_time": 2.5e-7,
            "gamma_upper": 1.0, "gamma_lower": 0.5, "nominal_cost": 0.1, "vertex_costs": [0.5],
            "no_pulse_cost": 2.0, "solver_status": "optimal", "solve_seconds": 1.0}


def test_cache_dir_from_env(cache_dir):
    assert cache.cache_dir() == cache_dir


def test_cache_key_covers_every_field():
    base = PulseRequest(method="fir", plant_preset="khalate2012")
    keys = {cache.request_key(base)}
    for change in ({"method": "nominal"}, {"pulse_length": 49}, {"voltage_limit": 40.0}, {"reference_order": 7},
                   {"reference": [0.0, 1.0]}, {"sample_time": 1e-7}):
        keys.add(cache.request_key(PulseRequest(**{**base.__dict__, **change})))
    assert len(keys) == 7
    assert cache.request_key(PulseRequest(method="fir", plant_preset="khalate2012")) == cache.request_key(base)


def test_cache_concurrent_writers_and_readers(cache_dir):
    """Threads and processes writing the same key while others read: readers see nothing or a whole entry."""
    key = cache.request_key(PulseRequest(method="fir", plant_preset="khalate2012"))
    code = ("import sys; from ilc_core.pulse import cache; r = {'success': True, 'waveform': list(range(20000)), "
            "'message': sys.argv[1]}\nfor _ in range(15): cache.store(sys.argv[2], r)")
    procs = [subprocess.Popen([sys.executable, "-c", code, f"proc{i}", key], env=os.environ.copy())
             for i in range(3)]
    seen, bad = [], []

    def reader():
        for _ in range(200):
            hit = cache.load(key)
            if hit is not None:
                seen.append(hit["message"])
                if len(hit["waveform"]) != 20000:
                    bad.append(hit)

    def writer(tag):
        for _ in range(15):
            cache.store(key, _fake_response(tag))

    threads = [threading.Thread(target=reader)] + [threading.Thread(target=writer, args=(f"t{i}",)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(p.wait(timeout=60) == 0 for p in procs)
    assert not bad
    final = cache.load(key)
    assert final is not None and len(final["waveform"]) == 20000
    assert not list(cache_dir.glob("*.tmp"))
    json.loads((cache_dir / f"{key}.json").read_text())  # a complete JSON document


def test_cache_unreadable_entry_is_a_miss(cache_dir):
    key = cache.request_key(PulseRequest(method="fir", plant_preset="khalate2012"))
    cache_dir.mkdir(parents=True)
    (cache_dir / f"{key}.json").write_text('{"truncated": ')
    assert cache.load(key) is None


def test_lmi_margin_is_the_smallest_eigenvalue_at_the_solver_point():
    """sdp.lmi_margin: lambda_min / max(1, ||M||) of the psd() matrices (EPS I added back), scalar constraints
    ignored; negative when a solver's point violates an LMI, so such a point is never quoted as a bound."""
    import cvxpy as cp

    from ilc_core.pulse.sdp import EPS, lmi_margin, psd

    X, Y, w = cp.Variable((2, 2), symmetric=True), cp.Variable((3, 3), symmetric=True), cp.Variable()
    cons = [psd(X), psd(Y), w >= cp.trace(X)]
    X.value, Y.value, w.value = np.array([[4.0, 1.0], [1.0, 0.5]]), np.diag([0.5, 0.2, 2.0]), 0.0
    lam = np.linalg.eigvalsh(X.value)  # 0.2344, 4.2656: relative 0.2344 / 4.2656 (the scalar violation is ignored)
    assert lmi_margin(cons) == pytest.approx(min(lam[0] / lam[1], 0.2 / 2.0), rel=1e-9)
    Y.value = np.diag([0.5, -1e-3, 2.0])
    assert lmi_margin(cons) == pytest.approx(-1e-3 / 2.0, rel=1e-6)
    X.value, Y.value = np.diag([0.1, 0.2]), np.zeros((3, 3))  # singular: satisfied, but not strictly
    assert lmi_margin(cons) == pytest.approx(0.0, abs=1e-15)
    Y.value = -EPS * np.eye(3)
    assert lmi_margin(cons) == pytest.approx(-EPS, rel=1e-6)
