"""Identification from recorded trials: ilc_core.identification and `ilc identify` (issue 11 part 3).

Unit part: the FFT normal equations against the dense Toeplitz regressor, exact recovery of a
known third-order system from noise-free data, held-out VAF with noise against the noise-limited
bound, TC regularisation against least squares, ERA realisation and its order chosen on held-out
data. Issue part: three noisy trials of a simulated truth written as a real MCAP bag (and as CSV),
`ilc identify` as a subprocess, then norm-optimal ILC built on the identified description file
(loaded by ilc_core.description) drives that truth to a >= 10x lower NRMSE within 15 trials.
Bad input: exit code 2 and one line on stderr.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
import yaml
from scipy.signal import cont2discrete, lfilter

from ilc_core.identification import choose_order, estimate_markov, normal_equations, realise, vaf

# truth: K wb wn^2 / ((s + wb)(s^2 + 2 zeta wn s + wn^2)), a position axis [m/V], ZOH at 1 ms
T = 1e-3
N = 600
NOISE_STD = 2e-5  # [m] measurement noise, 2 % of the 1 mm stroke
WB, WN, ZETA, GAIN = 2 * np.pi * 30, 2 * np.pi * 60, 0.3, 1e-3


def truth_tf():
    num = [GAIN * WB * WN**2]
    den = np.polymul([1.0, WB], [1.0, 2 * ZETA * WN, WN**2])
    numd, dend, _ = cont2discrete((num, den), T, "zoh")
    return numd[0], dend


def impulse(num, den, n):
    x = np.zeros(n)
    x[0] = 1.0
    return lfilter(num, den, x)


def discrete3(d0: float = 0.0):
    """A stable discrete 3rd-order system (poles 0.8, 0.7 e^{+-0.4j}), h(0) = d0."""
    den = np.real(np.poly([0.8, 0.7 * np.exp(0.4j), 0.7 * np.exp(-0.4j)]))
    return np.array([d0, 0.5, -0.2, 0.1]), den


def dense_regressor(u, m):
    return scipy.linalg.toeplitz(u, np.zeros(m))  # Phi[k, i] = u(k - i)


# --- unit: estimation --------------------------------------------------------------------------------
def test_normal_equations_match_dense_regressor():
    rng = np.random.default_rng(0)
    u, y = rng.standard_normal(300), rng.standard_normal(300)
    Phi = dense_regressor(u, 40)
    R, b = normal_equations(u, y, 40)
    np.testing.assert_allclose(R, Phi.T @ Phi, rtol=0, atol=1e-11 * np.abs(Phi.T @ Phi).max())
    np.testing.assert_allclose(b, Phi.T @ y, rtol=0, atol=1e-11 * np.abs(Phi.T @ y).max())


@pytest.mark.parametrize("regularisation", ["auto", 0.0])
def test_noise_free_third_order_recovered(regularisation):
    num, den = discrete3()
    rng = np.random.default_rng(1)
    trials = [(u, lfilter(num, den, u)) for u in (rng.standard_normal(400), rng.standard_normal(700))]
    est = estimate_markov(trials, 120, regularisation)  # 0.8^120 ~ 2e-12: the truncated tail is negligible
    np.testing.assert_allclose(est.h, impulse(num, den, 120), rtol=0, atol=1e-8)
    assert est.dead_time == 0  # noise-free: nothing is zeroed by the significance test (std = 0)


def test_ridge_weight_matches_dense_solution():
    num, den = discrete3(0.3)
    rng = np.random.default_rng(2)
    trials = [(u, lfilter(num, den, u) + 0.1 * rng.standard_normal(u.size)) for u in rng.standard_normal((2, 250))]
    Phi = np.vstack([dense_regressor(u, 30) for u, _ in trials])
    y = np.concatenate([y for _, y in trials])
    alpha = 5.0
    expected = np.linalg.solve(Phi.T @ Phi + alpha * np.eye(30), Phi.T @ y)
    est = estimate_markov(trials, 30, alpha)
    np.testing.assert_allclose(est.h, expected, rtol=1e-10, atol=1e-12)
    assert est.method == "ridge" and est.dead_time == 0  # h(0) = 0.3 is significant


def noisy_trials(seed, noise_rel, n=600, count=3):
    num, den = discrete3()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        u = rng.standard_normal(n)
        y = lfilter(num, den, u)
        out.append((u, y, y + noise_rel * np.std(y) * rng.standard_normal(n)))
    return out


@pytest.mark.parametrize("seed", [3, 4])
def test_noisy_vaf_on_held_out_trial_near_noise_bound(seed):
    trials = noisy_trials(seed, 0.1)
    est = estimate_markov([(u, yn) for u, _, yn in trials[:2]], 150)
    u, y_clean, y = trials[2]
    bound = 100 * (1 - np.var(y - y_clean) / np.var(y))  # the VAF of the exact model on this trial (~99 %)
    score = vaf(y, est.predict(u))
    assert bound - 0.3 < score <= bound + 0.1
    assert vaf(y_clean, est.predict(u)) > 99.8  # against the noise-free output
    assert est.dead_time == 1  # h(0) = 0 is found insignificant and set to exactly zero
    assert est.h[0] == 0.0 and abs(est.h[1] - 0.5) < 5 * est.std[1]


def test_tc_beats_least_squares_at_high_noise():
    trials = noisy_trials(5, 0.3)
    u, y_clean, _ = trials[2]
    errors = {}
    for reg in ("auto", 0.0):
        est = estimate_markov([(u, yn) for u, _, yn in trials[:2]], 150, reg)
        errors[reg] = np.sum((y_clean - est.predict(u)) ** 2)
    assert errors["auto"] < 0.5 * errors[0.0]


def test_vaf_values():
    y = np.sin(np.linspace(0, 20, 500))
    assert vaf(y, y) == pytest.approx(100.0)
    assert vaf(y, 0.9 * y) == pytest.approx(99.0)  # var(0.1 y) / var(y) = 0.01
    assert vaf(y, y + 3.0) == pytest.approx(100.0)  # an offset is not variance
    assert vaf(y, np.zeros_like(y)) == pytest.approx(0.0)
    with pytest.raises(ValueError, match="zero variance"):
        vaf(np.ones(10), np.zeros(10))


# --- unit: realisation -------------------------------------------------------------------------------
@pytest.mark.parametrize("d0", [0.0, 0.3])
def test_era_realisation_reproduces_h(d0):
    num, den = discrete3(d0)
    h = impulse(num, den, 150)
    ss = realise(h, 3, 0.01)
    np.testing.assert_allclose(ss.impulse_response(150), h, rtol=0, atol=1e-9)
    assert ss.D == d0 and ss.B.shape == (3, 1) and ss.C.shape == (1, 3) and ss.sample_time == 0.01
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(ss.A)), np.sort_complex(np.roots(den)), atol=1e-8)


def test_choose_order_finds_the_third_order_on_held_out_data():
    trials = noisy_trials(6, 0.05)
    est = estimate_markov([(u, yn) for u, _, yn in trials[:2]], 150)
    order, scores = choose_order(est.h, trials[2][0], trials[2][2], 1e-3, max_order=8)
    assert order == 3 and sorted(scores) == list(range(1, 9))
    assert scores[3] > scores[2] + 0.2  # a second-order model misses a pole


# --- unit: bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("trials, length, reg, match", [
    ([(np.ones(10), np.ones(10))], 20, "auto", "trial 0 has 10 samples, fewer than the 20"),
    ([(np.ones(30), np.r_[np.ones(29), np.nan])], 5, "auto", "trial 0: y has 1 non-finite sample.*k=29"),
    ([(np.ones(30), np.ones(31))], 5, "auto", "u has 30 samples and y 31"),
    ([(np.zeros(30), np.ones(30))], 5, "auto", "identically zero"),
    ([(np.ones(30), np.ones(30))], 5, "gcv", "'auto' or a ridge weight"),
    ([(np.ones(30), np.ones(30))], 5, -1.0, "finite and >= 0"),
    ([(np.ones(30), np.ones(30))], 0, "auto", "integer >= 1"),
    ([], 5, "auto", "no trials"),
])
def test_estimate_bad_input(trials, length, reg, match):
    with pytest.raises(ValueError, match=match):
        estimate_markov(trials, length, reg)


def test_least_squares_rank_deficient_and_realise_bad_order():
    with pytest.raises(ValueError, match="rank-deficient"):
        estimate_markov([(np.r_[np.zeros(29), 1.0], np.ones(30))], 5, 0.0)  # a last-sample pulse excites h(0) only
    h = impulse(*discrete3(), 20)
    with pytest.raises(ValueError, match="too few for an order-10"):
        realise(h, 10, 1e-3)
    with pytest.raises(ValueError, match="sample_time"):
        realise(h, 3, 0.0)


# --- the test: recorded trials -> `ilc identify` -> norm-optimal ILC on the truth -------------
def min_jerk_reference():
    s = np.linspace(0.0, 1.0, 400)
    return 1e-3 * np.r_[10 * s**3 - 15 * s**4 + 6 * s**5, np.ones(N - 400)]  # 1 mm stroke, then dwell [m]


def excitations(rng):
    """Three feedback-free inputs [V]: white noise, a random-phase multisine to 200 Hz, a random binary signal."""
    k = np.arange(N)
    freqs = np.arange(1, 121) / (N * T)  # 1.67 .. 200 Hz
    multisine = np.sum(np.cos(2 * np.pi * freqs[:, None] * k[None, :] * T + rng.uniform(0, 2 * np.pi, (120, 1))), 0)
    binary = np.repeat(rng.choice([-1.0, 1.0], N // 5), 5)
    return [rng.standard_normal(N), multisine / np.std(multisine), binary]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Three noisy trials of the truth, written as a trial_logger-style bag and as CSV."""
    from ilc_topics.validation import to_array
    from rclpy.serialization import serialize_message

    from ilc_msgs.msg import Trial
    from ilc_nodes.bag import BagWriter

    num, den = truth_tf()
    rng = np.random.default_rng(11)
    r = min_jerk_reference()
    directory = tmp_path_factory.mktemp("identify")
    w = BagWriter(directory / "bag")
    cid = w.add_topic("/axis/trial", "ilc_msgs/msg/Trial")
    rows = ["trial,u,y"]
    for k, u in enumerate(excitations(rng)):
        y = lfilter(num, den, u) + NOISE_STD * rng.standard_normal(N)
        m = Trial()
        m.plant, m.trial, m.sample_time, m.feedforward_trial = "axis", k, T, k
        m.reference, m.input, m.output = to_array(r), to_array(u), to_array(y)
        w.write(cid, serialize_message(m), 10**9 * (k + 1))
        rows += [f"{k},{a!r},{b!r}" for a, b in zip(u.tolist(), y.tolist())]
    w.close()
    (directory / "trials.csv").write_text("\n".join(rows) + "\n")
    np.save(directory / "ref.npy", r)
    return directory


def ilc(*args):
    p = subprocess.run([sys.executable, "-m", "ilc_nodes.cli.main", "identify", *map(str, args)],
                       capture_output=True, text=True, timeout=120)
    return p.returncode, p.stdout, p.stderr


def identify_json(*args) -> dict:
    code, out, err = ilc(*args, "--json")
    assert code == 0, err
    return json.loads(out)


def run_norm_optimal(model_file, trials: int) -> list[float]:
    """NRMSE of trials 0..trials-1 of norm-optimal ILC built on the identified file, run on the noisy truth."""
    from ilc_core.description import load_description
    from ilc_core.laws.norm_optimal import NormOptimalLaw
    from ilc_core.metrics import nrmse

    plant = load_description(model_file)
    r, system = plant.reference, plant.model
    law = NormOptimalLaw(r, system.lifted(r.size), weight_error=1.0, weight_input=0.0,
                         weight_change=1e-2 * system.dc_gain**2)
    num, den = truth_tf()
    rng = np.random.default_rng(12)
    u, out = law.initial_input(), []
    for _ in range(trials):
        y = lfilter(num, den, u) + NOISE_STD * rng.standard_normal(r.size)
        out.append(nrmse(r, y))
        u = law.update(u, y)
    return out


@pytest.mark.parametrize("order", [["--order", 3], []], ids=["state_space", "impulse_response"])
def test_identified_model_drives_norm_optimal_ilc_on_the_truth(recorded, tmp_path, order):
    info = identify_json(recorded / "bag", "-o", tmp_path / "axis.yaml", *order)
    assert info["model_type"] == ("state_space" if order else "impulse_response")
    assert info["order"] == 3 and info["length"] == N // 4 and info["relative_degree"] == 1  # as the ZOH truth
    assert info["trials_used"] == [0, 1] and info["validation_trial"] == 2
    noise_bound = 100 * (1 - NOISE_STD**2 / np.var(y_recorded(recorded, 2)))  # exact model's expected VAF
    assert noise_bound - 0.1 < info["vaf_percent"] < noise_bound + 0.1
    doc = yaml.safe_load((tmp_path / "axis.yaml").read_text())
    assert doc["name"] == "axis" and doc["sample_time"] == T and doc["reference"] == {"file": "axis_ref.csv"}
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "axis_ref.csv"), min_jerk_reference())
    from ilc_core.description import load_description

    poles = load_description(tmp_path / "axis.yaml").model.poles()  # state space, or h's ERA realisation
    np.testing.assert_allclose(np.sort(np.abs(poles)), np.sort(np.abs(np.roots(truth_tf()[1]))), rtol=0.02)
    errors = run_norm_optimal(tmp_path / "axis.yaml", 15)
    assert errors[-1] <= errors[0] / 10, errors


def y_recorded(recorded, trial: int) -> np.ndarray:
    rows = np.loadtxt(recorded / "trials.csv", delimiter=",", skiprows=1)
    return rows[rows[:, 0] == trial, 2]


def test_csv_and_bag_give_the_same_impulse_response(recorded, tmp_path):
    from_bag = identify_json(recorded / "bag", "-o", tmp_path / "bag.yaml")
    from_csv = identify_json(recorded / "trials.csv", "-o", tmp_path / "csv.yaml", "--sample-time", T,
                             "--input-unit", "V", "--output-unit", "m", "--reference", recorded / "ref.npy")
    for info in (from_bag, from_csv):
        assert info["model_type"] == "impulse_response" and info["order"] == 3
        assert info["regularisation"]["method"] == "tc" and info["regularisation"]["dead_time"] == 1
    assert from_csv["vaf_percent"] == pytest.approx(from_bag["vaf_percent"], abs=1e-9)
    h_bag, h_csv = np.load(tmp_path / "bag_h.npy"), np.load(tmp_path / "csv_h.npy")
    np.testing.assert_allclose(h_csv, h_bag, rtol=1e-12, atol=1e-18)  # CSV holds the same samples (repr)
    np.testing.assert_allclose(h_bag, impulse(*truth_tf(), N // 4), rtol=0, atol=0.02 * np.abs(h_bag).max())
    doc = yaml.safe_load((tmp_path / "csv.yaml").read_text())
    assert doc["model"] == {"type": "impulse_response", "file": "csv_h.npy", "order": 3}
    assert doc["units"] == {"input": "V", "output": "m"} and doc["reference"] == {"file": "csv_ref.csv"}
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "csv_ref.csv"), min_jerk_reference())


def test_validation_trial_and_length_options(recorded, tmp_path):
    info = identify_json(recorded / "bag", "-o", tmp_path / "m.yaml", "--validation", 0, "--length", 60)
    assert info["trials_used"] == [1, 2] and info["validation_trial"] == 0 and info["length"] == 60
    assert np.load(tmp_path / "m_h.npy").shape == (60,)
    code, out, err = ilc(recorded / "bag", "-o", tmp_path / "t.yaml", "--order", 3)
    assert code == 0, err
    assert "VAF on trial 2" in out and "state space of order 3" in out and "dead time 1" in out


def one_line_error(*args) -> str:
    code, out, err = ilc(*args)
    assert code == 2 and out == "", (code, out, err)
    assert err.startswith("ilc: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def write_trials(directory, trials: int, topic="/axis/trial", msgtype="ilc_msgs/msg/Trial"):
    from ilc_topics.validation import to_array
    from rclpy.serialization import serialize_message

    from ilc_msgs.msg import LearningStatus, Trial
    from ilc_nodes.bag import BagWriter

    w = BagWriter(directory)
    cid = w.add_topic(topic, msgtype)
    for k in range(trials):
        if msgtype.endswith("Trial"):
            m = Trial()
            m.plant, m.trial, m.sample_time = "axis", k, T
            m.reference, m.input, m.output = to_array(np.zeros(50)), to_array(np.ones(50)), to_array(np.ones(50))
        else:
            m = LearningStatus()
            m.trial = k
        w.write(cid, serialize_message(m), 10**9 * (k + 1))
    w.close()
    return directory


def test_bad_sources_one_line_errors(tmp_path):
    out = tmp_path / "m.yaml"
    assert "does not exist" in one_line_error(tmp_path / "missing", "-o", out)
    (tmp_path / "text.mcap").write_text("u,y\n1,2\n")
    assert "is not an MCAP file" in one_line_error(tmp_path / "text.mcap", "-o", out)
    status = write_trials(tmp_path / "status", 3, "/axis/learning_status", "ilc_msgs/msg/LearningStatus")
    assert "has no ilc_msgs/msg/Trial messages" in one_line_error(status, "-o", out)
    single = write_trials(tmp_path / "single", 1)
    assert "needs at least 2" in one_line_error(single, "-o", out)
    assert "no such trial" in one_line_error(write_trials(tmp_path / "two", 2), "-o", out, "--validation", 7)
    assert not out.exists()


def test_bad_csv_and_options_one_line_errors(recorded, tmp_path):
    out = tmp_path / "m.yaml"
    (tmp_path / "one.csv").write_text("u,y\n" + "".join(f"{k},{k}\n" for k in range(20)))
    assert "needs at least 2" in one_line_error(tmp_path / "one.csv", "-o", out, "--sample-time", T)
    (tmp_path / "nan.csv").write_text("trial,u,y\n0,1,2\n0,x,3\n")
    assert "row 3 column u is not a number" in one_line_error(tmp_path / "nan.csv", "-o", out, "--sample-time", T)
    (tmp_path / "inf.csv").write_text("trial,u,y\n0,1,2\n0,1,3\n1,1,inf\n1,2,2\n")
    assert "trial 1: the output has 1 non-finite sample(s), first at k=0" in one_line_error(
        tmp_path / "inf.csv", "-o", out, "--sample-time", T)
    (tmp_path / "cols.csv").write_text("a,b\n1,2\n")
    assert "must name the columns u and y" in one_line_error(tmp_path / "cols.csv", "-o", out, "--sample-time", T)
    assert "--sample-time" in one_line_error(recorded / "trials.csv", "-o", out)  # no t column
    assert "give --reference" in one_line_error(recorded / "trials.csv", "-o", out, "--sample-time", T)
    assert "--order 80" in one_line_error(recorded / "bag", "-o", out, "--order", 80)
    assert "--length 900 exceeds" in one_line_error(recorded / "bag", "-o", out, "--length", 900)
    assert "--regularisation" in one_line_error(recorded / "bag", "-o", out, "--regularisation", "gcv")
    assert not out.exists()


def test_plant_choice_in_a_bag_with_two_plants(tmp_path):
    from ilc_topics.validation import to_array
    from rclpy.serialization import serialize_message

    from ilc_msgs.msg import Trial
    from ilc_nodes.bag import BagWriter

    num, den = discrete3()
    rng = np.random.default_rng(9)
    w = BagWriter(tmp_path / "bag")
    for plant, gain in (("left", 1.0), ("right", -2.0)):
        cid = w.add_topic(f"/{plant}/trial", "ilc_msgs/msg/Trial")
        for k in range(3):
            u = rng.standard_normal(200)
            m = Trial()
            m.plant, m.trial, m.sample_time = plant, k, 0.01
            m.reference, m.input = to_array(np.zeros(200)), to_array(u)
            m.output = to_array(gain * lfilter(num, den, u) + 1e-3 * rng.standard_normal(200))
            w.write(cid, serialize_message(m), 10**9 * (k + 1))
    w.close()
    err = one_line_error(tmp_path / "bag", "-o", tmp_path / "m.yaml")
    assert "several plants (left on /left/trial, right on /right/trial): choose one with --plant" in err
    assert "no trials of plant 'up'" in one_line_error(tmp_path / "bag", "-o", tmp_path / "m.yaml", "--plant", "up")
    info = identify_json(tmp_path / "bag", "-o", tmp_path / "m.yaml", "--plant", "right", "--length", 40)
    assert info["name"] == "right" and info["sample_time"] == 0.01 and info["vaf_percent"] > 99.9
    np.testing.assert_allclose(np.load(tmp_path / "m_h.npy"), -2 * impulse(num, den, 40), atol=0.01)
