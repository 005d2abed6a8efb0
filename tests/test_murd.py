"""mu-RD surrogate axes (Bristow & Alleyne Sec. IV, Table 1, Fig. 4) and their setups.

The X/Y/Z closed loops, friction, unmodelled modes and the 3-D lattice path are a documented
SURROGATE (params.yaml): the paper gives no models. Trial length N = 6430 samples (6.43 s at 1 kHz,
two woodpile layers of six 3 mm lines); the two 150-trial runs below take about a minute together.
"""

import json
import math
import os
import pathlib
import subprocess

import numpy as np
import pytest

from ilc_core.law import LawError
from ilc_core.persist import load_state, save_state
from sim_plants.experiment import run_experiment
from sim_plants.murd.contour import ContourMetric
from sim_plants.murd.setup import AXES, MurdSetup, default_path
from sim_plants.registry import get_setup

ROOT = pathlib.Path(__file__).resolve().parents[1]
TABLE1 = {  # Bristow Table 1 [um]
    "initial": {"x_max_abs": 117, "x_rms": 63.62, "y_max_abs": 69, "y_rms": 48.73, "contour_error": 110},
    "causal": {"x_max_abs": 16, "x_rms": 2.65, "y_max_abs": 19, "y_rms": 3.26, "contour_error": 10},
}


@pytest.fixture(scope="module")
def causal():
    return MurdSetup().run_experiment("adaptive-q", 150)


@pytest.fixture(scope="module")
def noncausal():
    return MurdSetup().run_experiment("adaptive-q-noncausal", 150)


def rms_um(result, axis):
    return np.array([1e6 * row[f"{axis}_rms"] for row in result["trials"]])


# --- surrogate calibration and path ---------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_no_ilc_errors_match_table1_row1_within_10_percent(seed):
    path = default_path()
    for axis in ("x", "y"):
        setup = get_setup(f"murd-{axis}")
        r = path[:, AXES.index(axis)]
        e = r - setup.truth(r, seed=seed).run_trial(np.zeros(r.size)).output
        assert 1e6 * np.max(np.abs(e)) == pytest.approx(TABLE1["initial"][f"{axis}_max_abs"], rel=0.10)
        assert 1e6 * np.sqrt(np.mean(e**2)) == pytest.approx(TABLE1["initial"][f"{axis}_rms"], rel=0.10)


def test_path_has_many_accelerations_and_z_steps():
    path = default_path()
    assert path.shape == (6430, 3) and np.all(path[0] == 0)
    speed = np.linalg.norm(np.diff(path, axis=0), axis=1) / 1e-3
    moving = speed > 1e-6
    starts = np.count_nonzero(moving[1:] & ~moving[:-1])
    assert starts >= 20  # every corner is a stop: >= 20 acceleration and deceleration phases
    z = path[:, 2]
    assert np.all(np.diff(z) >= 0) and z[-1] == pytest.approx(3e-4)  # one Z step between the two layers
    assert speed.max() <= 1e-2 * (1 + 1e-9)


def test_contour_metric_against_brute_force():
    path = default_path()[::7]
    metric = ContourMetric(path)
    assert metric.max_error(path) < 1e-12
    rng = np.random.default_rng(0)
    pts = path[rng.integers(0, len(path), 200)] + rng.normal(0, 2e-5, (200, 3))
    a, b = metric.vertices[:-1], metric.vertices[1:]
    ab = b - a
    t = np.clip(np.einsum("nkd,kd->nk", pts[:, None] - a, ab) / np.einsum("kd,kd->k", ab, ab), 0, 1)
    brute = np.linalg.norm(pts[:, None] - (a + t[..., None] * ab), axis=2).min(axis=1)
    np.testing.assert_allclose(metric.distances(pts), brute, atol=1e-12)


# --- Table 1 shape and Fig. 4 narrative ------------------------------------------------------------
def test_causal_adaptive_q_table1_shape(causal):
    x, y = rms_um(causal, "x"), rms_um(causal, "y")
    final = causal["table1_um"]["final"]
    assert x[0] / x[-1] >= 10 and y[0] / y[-1] >= 8
    assert final["contour_error"] <= 15
    assert np.all(x <= x[0]) and np.all(y <= y[0]) and x[-20:].max() < 1.3 * x[-1]  # no divergence
    for axis in AXES:
        assert causal["switches"][axis] == list(range(14, 150, 15))  # dwell 15
        cert = causal["certificates"][axis]  # eq. (10) on every candidate Q: accepted, margin < 1
        assert all(cert["accepted"]) and len(cert["value"]) == 10 and max(cert["value"]) < 1
        assert "Q switch 10 accepted" in cert["message"]


def test_fig4_narrative(causal):
    for axis in ("x", "y"):
        e = rms_um(causal, axis)
        assert e[14] < 0.5 * e[0]  # large drop before the first switch (low-bandwidth Q)
        after = [e[s + 15] for s in range(14, 135, 15)]
        assert e[-1] < 0.5 * e[14] and np.count_nonzero(np.diff([e[14], *after]) < 0) >= 6  # drops after switches


def test_noncausal_beats_causal_in_every_table1_category(causal, noncausal):
    c, n = causal["table1_um"]["final"], noncausal["table1_um"]["final"]
    for key in TABLE1["causal"]:
        assert n[key] < c[key], key


# --- interfaces used by the learner node and the CLI -----------------------------------------------
def test_single_axis_interface_and_state_round_trip(tmp_path):
    setup = get_setup("murd-y")
    r = setup.default_reference()
    law = setup.make_law("adaptive-q", r, {"dwell": 3, "pseudo_half_width": 100})
    twin = setup.make_law("adaptive-q", r, {"dwell": 3, "pseudo_half_width": 100})
    plant = setup.truth(r, seed=3)
    u = law.initial_input()
    for _ in range(4):
        res = plant.run_trial(u)
        u = law.update(res.input, res.output)
    save_state(tmp_path / "law.npz", law.get_state())
    twin.set_state(load_state(tmp_path / "law.npz"))
    res = plant.run_trial(u)
    for _ in range(3):  # crosses the second switch
        a, b = law.update(res.input, res.output), twin.update(res.input, res.output)
        np.testing.assert_array_equal(a, b)
        res = plant.run_trial(a)
    assert law.switches == twin.switches == 2


@pytest.mark.parametrize("law", ["none", "ptype", "pd", "norm-optimal", "adaptive-q", "adaptive-q-noncausal"])
def test_every_law_runs_through_run_experiment(law):
    result = run_experiment("murd-z", law, 3)
    assert result["plant"] == "murd-z" and len(result["trials"]) == 3
    assert all(math.isfinite(row["rms"]) for row in result["trials"])


def test_cli_json_for_murd():
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    out = subprocess.run([str(ROOT / "ilc"), "experiment", "murd", "--law", "pd", "--trials", "2", "--json"],
                         capture_output=True, text=True, check=True, env=env, timeout=120)
    data = json.loads(out.stdout)
    assert data["plant"] == "murd" and len(data["trials"]) == 2
    assert {"contour_error", "x_rms", "y_max_abs", "z_rms", "nrmse"} <= set(data["trials"][0])


@pytest.mark.parametrize("plant,law", [("murd-x", "adaptive-q"), ("murd-y", "adaptive-q-noncausal"),
                                       ("murd-z", "norm-optimal")])
def test_cli_json_for_single_axes(plant, law):
    """16 trials cross the first Q switch (dwell 15); pseudo-WVD keeps the switch cheap."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    cmd = [str(ROOT / "ilc"), "experiment", plant, "--law", law, "--trials", "16", "--json"]
    if law.startswith("adaptive"):
        cmd += ["--option", "pseudo_half_width=100"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env, timeout=120)
    data = json.loads(out.stdout)
    assert data["plant"] == plant and data["law"] == law and len(data["trials"]) == 16
    assert len(data["update_seconds"]) == 16
    rms = [row["rms"] for row in data["trials"]]
    assert rms[-1] < 0.7 * rms[0]


def test_bad_options_and_inputs():
    setup = get_setup("murd-x")
    r = setup.default_reference()
    with pytest.raises(LawError, match="unknown option.*bogus"):
        setup.make_law("pd", r, {"bogus": 1})
    with pytest.raises(LawError, match="not available"):
        setup.make_law("ililc", r)
    with pytest.raises(LawError, match="Omega_0"):
        setup.make_law("adaptive-q", r, {"omega0_hz": 1.0})
    with pytest.raises(ValueError, match="model error"):
        setup.truth(r, model_error=float("nan"))
    with pytest.raises(ValueError, match="N x 3"):
        MurdSetup().reference(_write(np.zeros((10, 2))))


def _write(array):
    import tempfile

    fd, name = tempfile.mkstemp(suffix=".npy")
    os.close(fd)
    np.save(name, array)
    return name
