"""`./ilc pulse design|sweep|request` as real subprocesses (fast methods: FIR, Lemma 1 on a small reference).

The designs track the documented surrogate reference (extraction 4.2); the paper's y_ref is not available.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
KEYS = {"waveform", "sample_time", "gamma_upper", "gamma_lower", "grid_worst_case", "nominal_bound", "nominal_cost",
        "vertex_costs", "no_pulse_cost", "nominal_cost_samples", "vertex_costs_samples", "no_pulse_cost_samples",
        "reference_fit_error", "certificate", "cached", "status", "solver_status", "solve_seconds", "success",
        "message"}


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    return {**os.environ, "ILC_CACHE_DIR": str(tmp_path_factory.mktemp("pulse-cli-cache"))}


def ilc(env, *args, timeout=180):
    return subprocess.run([str(REPO / "ilc"), *args], capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=REPO)


def test_design_json_keys_and_cache_hit(env):
    """Lemma 1: nominal_bound (certified for the returned samples) and no gamma_upper; a second process is
    answered from the cache with cached = true and the original solve time."""
    first = ilc(env, "pulse", "design", "--method", "nominal", "--reference-order", "2", "--json")
    assert first.returncode == 0, first.stderr
    obj = json.loads(first.stdout)
    assert set(obj) == KEYS
    assert obj["success"] and obj["status"] == "optimal" and obj["cached"] is False
    assert len(obj["waveform"]) == 800 and obj["sample_time"] == pytest.approx(0.25e-6)
    assert len(obj["vertex_costs"]) == 4 == len(obj["vertex_costs_samples"])
    assert obj["gamma_upper"] is None and obj["certificate"]["kind"] == "nominal"
    assert obj["nominal_cost"] <= obj["nominal_bound"] <= obj["nominal_cost"] * (1 + 1e-3)
    assert obj["gamma_lower"] == obj["grid_worst_case"] >= max(obj["vertex_costs"]) - 1e-9
    files = list(pathlib.Path(env["ILC_CACHE_DIR"]).glob("*.json"))
    assert len(files) == 1
    second = ilc(env, "pulse", "design", "--method", "nominal", "--reference-order", "2", "--json")
    assert second.returncode == 0
    hit = json.loads(second.stdout)
    assert hit["cached"] is True and {**hit, "cached": False} == obj  # same answer, same (original) solve_seconds
    assert files[0].stat().st_mtime == list(pathlib.Path(env["ILC_CACHE_DIR"]).glob("*.json"))[0].stat().st_mtime
    text = ilc(env, "pulse", "design", "--method", "nominal", "--reference-order", "2")
    assert text.returncode == 0 and "(cached)" in text.stdout and "against the reference samples" in text.stdout


def test_design_robust_common_printed_polytope_is_refused_with_the_reason(env):
    out = ilc(env, "pulse", "design", "--method", "robust-common", "--json")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    obj = json.loads(out.stdout)
    assert obj["success"] is False and obj["gamma_upper"] is None and obj["certificate"]["kind"] == "infeasible"
    assert ("Theorem 1 infeasible: the vertex polytope is not quadratically stable (common contraction rate "
            "1.00089 > 1)") in obj["message"] and "robust-pdlf" in out.stderr


def test_design_fir_voltage_limit_and_vertices_file(env, tmp_path):
    verts = tmp_path / "v.csv"
    verts.write_text("# Delta1, Delta2\n0.008,0.012\n0.004,-0.006\n-0.006,-0.004\n")
    out = ilc(env, "pulse", "design", "--method", "fir", "--voltage-limit", "35", "--pulse-length", "40",
              "--vertices", str(verts), "--json")
    assert out.returncode == 0, out.stderr
    obj = json.loads(out.stdout)
    assert len(obj["waveform"]) == 40 and max(map(abs, obj["waveform"])) <= 35 * (1 + 1e-9)
    assert len(obj["vertex_costs"]) == 3
    text = ilc(env, "pulse", "design", "--method", "fir", "--voltage-limit", "35", "--pulse-length", "40",
               "--vertices", str(verts))
    assert text.returncode == 0 and "max |u| = 35 V" in text.stdout and "against the reference samples" in text.stdout


def test_design_with_reference_file(env, tmp_path):
    from ilc_core.pulse.reference import surrogate_samples
    from sim_plants.inkjet import channel

    num, den = channel.transfer_function()
    y = surrogate_samples(num, den, channel.PARAMS["surrogate_reference"])
    path = tmp_path / "yref.npy"
    np.save(path, 0.5 * y)
    out = ilc(env, "pulse", "design", "--method", "fir", "--reference", str(path), "--reference-order", "8", "--json")
    assert out.returncode == 0, out.stderr
    obj = json.loads(out.stdout)
    assert obj["no_pulse_cost"] == pytest.approx(0.25 * 186.16, rel=1e-3)  # ||H_ref||^2 scales with the square
    assert obj["no_pulse_cost_samples"] == pytest.approx(0.25 * float(y @ y), rel=1e-12)  # the samples given
    assert obj["reference_fit_error"] == pytest.approx(0.075, abs=5e-4)
    assert obj["gamma_upper"] is None and obj["grid_worst_case"] == obj["gamma_lower"]
    assert "reference realised by ERA order 8" in obj["message"]


@pytest.mark.parametrize("args, message", [
    (["pulse", "design", "--reference", "/nonexistent/y.csv"], "cannot read --reference"),
    (["pulse", "design", "--vertices", "/nonexistent/v.csv"], "cannot read --vertices"),
    (["pulse", "design", "--method", "fir", "--voltage-limit", "-3"], "voltage_limit must be"),
    (["pulse", "design", "--method", "fir", "--pulse-length", "-3"], "--pulse-length"),
    (["pulse", "sweep", "--dod", "5e3:40e3"], "expected START:STOP:COUNT"),
    (["pulse", "sweep", "--dod", "40e3:5e3:4"], "START <= STOP"),
    (["pulse", "sweep", "--dod", "5e3:9e6:4", "--method", "trapezoid"], "above the sample rate"),
    (["pulse", "sweep", "--drops", "0", "--method", "trapezoid"], "--drops must be"),
])
def test_bad_arguments_are_clear_errors(env, args, message):
    out = ilc(env, *args, timeout=120)
    assert out.returncode == 2
    assert message in out.stderr, out.stderr
    assert "Traceback" not in out.stderr


def test_bad_vertices_file_shape(env, tmp_path):
    verts = tmp_path / "v.csv"
    verts.write_text("0.1,0.2,0.3\n")
    out = ilc(env, "pulse", "design", "--method", "fir", "--vertices", str(verts))
    assert out.returncode == 2 and "expected rows of 2 values" in out.stderr
    verts.write_text("0.005,0.005\n0.004,0.006\n")  # does not contain Delta = 0
    out = ilc(env, "pulse", "design", "--method", "fir", "--vertices", str(verts), "--json")
    assert out.returncode == 2 and "do not contain the nominal" in out.stderr
    assert json.loads(out.stdout)["success"] is False


def test_sweep_trapezoid_json(env):
    out = ilc(env, "pulse", "sweep", "--dod", "5e3:40e3:8", "--method", "trapezoid", "--drops", "6", "--json")
    assert out.returncode == 0, out.stderr
    obj = json.loads(out.stdout)
    assert obj["frequencies"] == pytest.approx(np.linspace(5e3, 40e3, 8).tolist())
    assert obj["eject_sample"] == 41 and obj["drops"] == 6
    p = obj["pulses"]["trapezoid"]
    assert len(p["models"]) == 5 and p["max_abs_u"] == 20.0
    assert np.asarray(p["models"][0]["velocities"]).shape == (8, 6)
    assert p["worst_spread"] == max(m["spread"] for m in p["models"])


def test_help_lists_the_options(env):
    out = ilc(env, "pulse", "design", "--help")
    for opt in ("--method", "--reference", "--pulse-length", "--voltage-limit", "--vertices", "--json"):
        assert opt in out.stdout
    out = ilc(env, "pulse", "request", "--help")
    assert "--service" in out.stdout and "--timeout" in out.stdout
