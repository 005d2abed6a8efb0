"""Plant description files: round trip, every malformed case named by file and key, paths, the examples."""

from __future__ import annotations

import copy
import pathlib

import numpy as np
import pytest
import yaml

from ilc_core.description import DescriptionError, dump_description, load_description
from ilc_core.lti import DiscreteLTI, model_report
from ilc_core.reference import min_jerk

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"

BASE = {
    "name": "joint1",
    "sample_time": 0.0025,
    "model": {"type": "transfer_function", "domain": "continuous", "num": [77.0], "den": [1.0, 8.8], "delay": 0},
    "input_limits": [-10.0, 10.0],
    "rate_limit": 0.5,
    "reference": {"min_jerk": {"stroke": 0.1, "samples": 200, "dwell": 50}},
    "truth": {"model": {"type": "transfer_function", "domain": "continuous", "num": [80.0], "den": [1.0, 9.0]},
              "noise_std": 1.0e-6},
    "units": {"input": "V", "output": "m"},
}


def write(folder: pathlib.Path, doc: dict, name: str = "plant.yaml") -> pathlib.Path:
    path = folder / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_complete_file_round_trips_through_dump_and_load(tmp_path):
    truth = DiscreteLTI.from_transfer_function([1.0, 0.3], [1.0, -1.1, 0.3], 0.001, delay=1)
    h = truth.impulse_response(300)
    r = min_jerk(0.02, 150, 40, lead=5)
    A = [[0.9, 0.05], [0.0, 0.8]]
    written = dump_description(
        tmp_path / "axis.yaml", "axis", 0.001, {"type": "impulse_response", "file": "axis_h.npy", "delay": 0},
        {"file": "ref.csv"}, arrays={"axis_h.npy": h, "ref.csv": r},
        truth_block={"model": {"type": "state_space", "domain": "discrete", "A": np.array(A), "B": np.array([1.0, 0.5]),
                               "C": [[0.2, 0.1]], "D": np.float64(0.0), "delay": 2}, "noise_std": 2e-6},
        input_limits=(-3.0, 4.0), rate_limit=0.25, units={"input": "V", "output": "m"})
    loaded = load_description(tmp_path / "axis.yaml")
    for d in (written, loaded):
        assert (d.name, d.sample_time, d.input_limits, d.rate_limit, d.noise_std) == ("axis", 0.001, (-3.0, 4.0),
                                                                                        0.25, 2e-6)
        assert d.units == {"input": "V", "output": "m"}
        np.testing.assert_array_equal(d.model.markov, h)
        np.testing.assert_allclose(d.reference, r, rtol=0, atol=0)  # %.17g round-trips float64 exactly
        np.testing.assert_array_equal(d.truth.A[:2, :2], A)
        assert d.truth.relative_degree == 3 and d.model.relative_degree == truth.relative_degree
    assert loaded.raw["model"]["file"] == "axis_h.npy"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["axis.yaml", "axis_h.npy", "ref.csv"]


def test_dump_of_an_invalid_file_leaves_nothing_behind(tmp_path):
    with pytest.raises(DescriptionError, match=r"bad\.yaml: model\.den: leading coefficient"):
        dump_description(tmp_path / "bad.yaml", "x", 0.01,
                         {"type": "transfer_function", "domain": "discrete", "num": [1.0], "den": [0.0, 1.0]},
                         {"file": "r.npy"}, arrays={"r.npy": np.ones(10)})
    assert list(tmp_path.iterdir()) == []


def test_defaults_of_optional_keys(tmp_path):
    doc = copy.deepcopy(BASE)
    for key in ("input_limits", "rate_limit", "truth", "units"):
        del doc[key]
    d = load_description(write(tmp_path, doc))
    assert d.input_limits == (-np.inf, np.inf) and d.rate_limit is None and d.noise_std == 0.0
    assert d.truth is d.model and d.units == {"input": "", "output": ""}
    assert d.reference.size == 250


def test_relative_paths_are_relative_to_the_file(tmp_path, monkeypatch):
    folder = tmp_path / "plants" / "j1"
    (folder / "data").mkdir(parents=True)
    np.savetxt(folder / "data" / "ref.csv", np.column_stack([np.arange(20) * 0.01, np.linspace(0, 1, 20)]),
               delimiter=",", header="t,r", comments="")
    np.save(folder / "data" / "h.npy", np.array([0.0, 0.5, 0.25, 0.125]))
    doc = copy.deepcopy(BASE)
    doc["reference"] = {"file": "data/ref.csv"}
    doc["model"] = {"type": "impulse_response", "file": "data/h.npy"}
    path = write(folder, doc)
    monkeypatch.chdir(tmp_path)
    d = load_description(pathlib.Path("plants/j1/plant.yaml"))
    np.testing.assert_allclose(d.reference, np.linspace(0, 1, 20))
    np.testing.assert_array_equal(d.model.markov, [0.0, 0.5, 0.25, 0.125])
    doc["reference"] = {"file": str(folder / "data" / "ref.csv")}  # absolute paths stay as they are
    with pytest.raises(DescriptionError, match=f"model.file: cannot read {tmp_path / 'data' / 'h.npy'}"):
        load_description(write(tmp_path, doc))  # ... and relative ones follow the file
    doc["model"]["file"] = str(folder / "data" / "h.npy")
    assert load_description(write(tmp_path, doc)).reference.size == 20
    assert path.exists()


def test_yaml_exponent_floats_without_a_dot_are_numbers(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(BASE, sort_keys=False).replace("1.0e-06", "1e-6").replace("0.0025", "25e-4"))
    d = load_description(path)
    assert d.noise_std == 1e-6 and d.sample_time == 0.0025


def _set(path: str, value):
    def mutate(doc):
        *parents, last = path.split(".")
        node = doc
        for key in parents:
            node = node[key]
        if value is KeyError:
            del node[last]
        else:
            node[last] = value
    return mutate


UNSTABLE = {"type": "transfer_function", "domain": "discrete", "num": [1.0], "den": [1.0, -1.05]}


@pytest.mark.parametrize("mutate, key, text", [
    (_set("model.num", [1.0, 2.0, 3.0]), "model.num", "improper transfer function"),
    (_set("model.den", [1.0, float("nan")]), "model.den", "finite"),
    (_set("model.num", [float("inf")]), "model.num", "finite"),
    (_set("model.den", [0.0, 1.0, 8.8]), "model.den", "leading coefficient"),
    (_set("model", {"type": "state_space", "domain": "discrete", "A": [[0.5, 0.1], [0.0, 0.2]], "B": [1.0, 0.0, 2.0],
                    "C": [1.0, 0.0]}), "model.B", r"expected shape \(2, 1\)"),
    (_set("model", {"type": "state_space", "domain": "discrete", "A": [[0.5, 0.1]], "B": [1.0], "C": [1.0]}),
     "model.A", "square"),
    (_set("model", {"type": "state_space", "domain": "discrete", "A": [[0.5]], "B": [1.0], "C": [[1.0, 2.0]]}),
     "model.C", r"expected shape \(1, 1\)"),
    (_set("sample_time", 0.0), "sample_time", "> 0"),
    (_set("sample_time", -0.001), "sample_time", "> 0"),
    (_set("sample_time", "fast"), "sample_time", "> 0"),
    (_set("model.type", "neural_net"), "model.type", "transfer_function, state_space, impulse_response"),
    (_set("model.domain", "laplace"), "model.domain", "continuous, discrete"),
    (_set("model.domain", KeyError), "model.domain", "missing"),
    (_set("model.delay", -1), "model.delay", "non-negative integer"),
    (_set("model.delay", 1.5), "model.delay", "non-negative integer"),
    (_set("model.gain", 3.0), "model.gain", "unknown key of type transfer_function"),
    (_set("model.A", [[1.0]]), "model.A", "unknown key"),
    (_set("colour", "red"), "colour", "unknown key"),
    (_set("name", KeyError), "name", "missing"),
    (_set("name", ""), "name", "non-empty string"),
    (_set("name", 3), "name", "non-empty string"),
    (_set("input_limits", [5.0, -5.0]), "input_limits", "lo < hi"),
    (_set("input_limits", [1.0]), "input_limits", r"\[lo, hi\]"),
    (_set("rate_limit", 0.0), "rate_limit", "> 0"),
    (_set("truth.noise_std", -1e-3), "truth.noise_std", ">= 0"),
    (_set("truth.seed", 3), "truth.seed", "unknown key"),
    (_set("truth.model.den", [0.0, 1.0]), "truth.model.den", "leading coefficient"),
    (_set("units.colour", "red"), "units.colour", "unknown key"),
    (_set("units.input", ""), "units.input", "non-empty string"),
    (_set("reference", {"file": "r.csv", "min_jerk": {"stroke": 1.0, "samples": 10}}), "reference", "exactly one"),
    (_set("reference", {"generator": "sine"}), "reference.generator", "unknown key"),
    (_set("reference.min_jerk.samples", 1), "reference.min_jerk.samples", "integer >= 2"),
    (_set("reference.min_jerk.stroke", KeyError), "reference.min_jerk.stroke", "missing"),
    (_set("reference.min_jerk", {"stroke": 0.1, "samples": 2}), "reference.min_jerk", "relative degree \\+ 2 = 3"),
    (_set("reference", {"file": "missing.csv"}), "reference.file", "cannot read"),
    (_set("reference", {"file": "wide.npy"}), "reference.file", r"1-D or a single column, got shape \(4, 3\)"),
    (_set("reference", {"file": "text.csv"}), "reference.file", "row 3 column 2 is not a number"),
    (_set("reference", {"file": "nan.npy"}), "reference.file", "non-finite"),
    (_set("model", {"type": "impulse_response", "file": "nowhere.npy"}), "model.file", "cannot read"),
    (_set("model", {"type": "impulse_response", "file": "zeros.npy"}), "model.file", "all samples are zero"),
    (_set("model", {"type": "impulse_response", "file": "wide.npy", "domain": "discrete"}), "model.domain",
     "unknown key of type impulse_response"),
])
def test_malformed_files_name_the_file_and_the_key(tmp_path, mutate, key, text):
    np.save(tmp_path / "wide.npy", np.ones((4, 3)))
    np.save(tmp_path / "nan.npy", np.array([0.0, np.nan, 1.0]))
    np.save(tmp_path / "zeros.npy", np.zeros(5))
    (tmp_path / "text.csv").write_text("t,r\n0.0,0.0\n0.1,abc\n")
    doc = copy.deepcopy(BASE)
    mutate(doc)
    path = write(tmp_path, doc)
    with pytest.raises(DescriptionError, match=text) as info:
        load_description(path)
    assert str(info.value).startswith(f"{path}: {key}: "), str(info.value)
    assert info.value.key == key and info.value.file == str(path)


@pytest.mark.parametrize("content, text", [
    ("name: a\n  sample_time: [1\n", "not valid YAML"),
    ("name: a\nname: b\n", "duplicate key 'name'"),
    ("- 1\n- 2\n", "expected a mapping"),
])
def test_unreadable_documents_name_the_file(tmp_path, content, text):
    path = tmp_path / "p.yaml"
    path.write_text(content)
    with pytest.raises(DescriptionError, match=text) as info:
        load_description(path)
    assert str(info.value).startswith(f"{path}: file: ")
    with pytest.raises(DescriptionError, match="file: cannot be read"):
        load_description(tmp_path / "absent.yaml")


def test_unstable_model_is_refused_for_a_law_that_needs_a_stable_one(tmp_path):
    doc = copy.deepcopy(BASE)
    doc["model"] = UNSTABLE
    d = load_description(write(tmp_path, doc))
    d.check_law("ptype")
    with pytest.raises(DescriptionError, match=r"plant\.yaml: model: adaptive-q does not apply.*poles.*1\.05"):
        d.check_law("adaptive-q")
    with pytest.raises(DescriptionError, match="model: unknown law 'magic'"):
        d.check_law("magic")


def test_examples_load_and_the_nmp_example_has_a_non_minimum_phase_zero():
    axis = load_description(EXAMPLES / "axis3" / "axis.yaml")
    assert axis.model.order == 3 + 1 and axis.model.relative_degree == 2 and axis.model.is_stable
    assert axis.model.dc_gain == pytest.approx(1.0) and axis.truth is not axis.model
    assert axis.reference.size == 850 and axis.reference[-1] == pytest.approx(0.1)
    nmp = load_description(EXAMPLES / "nmp" / "nmp.yaml")
    report = model_report(nmp.model)
    assert report["stable"] and not report["minimum_phase"]
    (zero,) = [z for z in report["zeros"] if z["non_minimum_phase"]]
    # a right-half-plane zero at s = 10 rad/s maps near e^{10 T} under ZOH (not exactly: ZOH zeros are not mapped)
    assert zero["abs"] > 1.0 and zero["re"] == pytest.approx(np.exp(10 * nmp.sample_time), rel=0.02)
    assert nmp.reference.size == 400 and nmp.units == {"input": "V", "output": "rad"}


# --- reference files and the min_jerk generator (ilc_core.reference) ---------------------------
def test_csv_references_with_header_comments_and_two_rows(tmp_path):
    from ilc_core.reference import load_reference

    (tmp_path / "a.csv").write_text("# exported\nt,r\n0.0,1.5\n\n0.1,2.5\n")
    np.testing.assert_array_equal(load_reference(tmp_path / "a.csv"), [1.5, 2.5])
    (tmp_path / "b.csv").write_text("0.25\n-1e-3\n")
    np.testing.assert_array_equal(load_reference(tmp_path / "b.csv"), [0.25, -1e-3])
    (tmp_path / "c.csv").write_text("t,r\n0,1\n0.1\n")
    with pytest.raises(ValueError, match=r"c\.csv: row 3 has 1 columns, expected 2"):
        load_reference(tmp_path / "c.csv")
    (tmp_path / "d.csv").write_text("t,r\n")
    with pytest.raises(ValueError, match=r"d\.csv: no numeric rows"):
        load_reference(tmp_path / "d.csv")


def test_min_jerk_is_a_rest_to_rest_move():
    stroke, n = -0.04, 401
    r = min_jerk(stroke, n, dwell=30, lead=7)
    move = r[7:7 + n]
    assert r.size == 7 + n + 30 and np.all(r[:7] == 0.0) and np.all(r[7 + n:] == stroke)
    assert move[0] == 0.0 and move[-1] == pytest.approx(stroke, abs=1e-15)
    np.testing.assert_allclose(move + move[::-1], stroke, atol=1e-15)  # point-symmetric about the midpoint
    v = np.diff(move) * (n - 1)  # ds-derivative: 30 s^2 (1 - s)^2 stroke, peak 1.875 stroke at s = 1/2
    assert np.max(np.abs(v)) == pytest.approx(1.875 * abs(stroke), rel=1e-4)
    assert abs(v[0]) < 1e-3 * abs(stroke) and abs(v[-1]) < 1e-3 * abs(stroke)
    for bad, key in (({"samples": 1}, "samples"), ({"dwell": -1}, "dwell"), ({"stroke": float("nan")}, "stroke")):
        args = {"stroke": 1.0, "samples": 10, **bad}
        with pytest.raises(ValueError, match=f"^{key}: expected"):
            min_jerk(**args)
