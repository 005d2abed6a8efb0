"""ROS graph end to end: real node processes (plant, learner, trial logger), random ROS_DOMAIN_ID.

The logged errors must equal the offline `ilc experiment` numbers of the same seed, and a
learner killed with SIGKILL must resume from its state file with the feedforward it had.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest

from ilc_core.persist import load_state
from ilc_nodes import logview
from ilc_nodes.graph import node_command, ros_args

pytestmark = [pytest.mark.ros, pytest.mark.timeout(150)]


def start(procs, tmp_path, label, node, ns="", params=None):
    log = open(tmp_path / f"{label}.log", "w")
    p = procs.start(node_command(node) + ros_args(ns, params or {}), stdout=log)
    log.close()
    p.label = label
    return p


def log_text(tmp_path, label) -> str:
    return (tmp_path / f"{label}.log").read_text()


def status_trials(monitor, topic) -> list[int]:
    return [int(m.trial) for m in monitor.messages(topic)]


def watch_status(monitor, ns):
    from ilc_topics.qos import STATUS_QOS

    from ilc_msgs.msg import LearningStatus

    return monitor.subscribe(f"{ns}/learning_status", LearningStatus, STATUS_QOS)


def assert_matches_offline(rows, plant, law, trials, seed=0):
    from sim_plants.experiment import run_experiment

    offline = run_experiment(plant, law, trials, seed=seed)["trials"]
    assert [r["trial"] for r in rows] == list(range(trials))
    for got, ref in zip(rows, offline):
        for key in ("nrmse", "rms", "max_abs"):
            assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=0), (got["trial"], key, got[key], ref[key])


def test_printhead_ililc_through_ros_equals_offline(procs, monitor, tmp_path):
    ns = "/printhead"
    sub = watch_status(monitor, ns)
    logger = start(procs, tmp_path, "logger", "trial_logger", params={"output": str(tmp_path / "bag"),
                                                                      "flush_period": 0.2})
    learner = start(procs, tmp_path, "learner", "learner", ns, {"model": "printhead", "law": "ililc"})
    monitor.wait_for(lambda: sub.get_publisher_count() > 0, 60, "learner up")
    plant = start(procs, tmp_path, "plant", "printhead", ns, {"n_trials": 10, "wait_for_subscribers": 2,
                                                              "feedforward_timeout": 30.0})
    monitor.wait_for(lambda: 9 in status_trials(monitor, f"{ns}/learning_status"), 90, "status of trial 9")
    for p in (plant, learner):
        assert procs.stop(p) == 0, log_text(tmp_path, p.label)
    assert procs.stop(logger, signal.SIGTERM) == 0, log_text(tmp_path, "logger")

    info = logview.info(tmp_path / "bag")
    assert info["complete"]
    counts = {t["topic"]: t["count"] for t in info["topics"]}
    assert counts == {f"{ns}/trial": 10, f"{ns}/feedforward": 11, f"{ns}/learning_status": 10}
    rows = info["plants"][0]["trials"]
    assert not any(r["stale"] for r in rows)
    assert [r["feedforward_trial"] for r in rows] == list(range(10))
    assert_matches_offline(rows, "printhead", "ililc", 10)
    nrmse = [r["nrmse"] for r in rows]
    assert nrmse[0] > nrmse[1] > nrmse[2] and nrmse[-1] < nrmse[0] / 5
    # the learner's own report agrees with the log
    status = sorted(monitor.messages(f"{ns}/learning_status"), key=lambda m: m.trial)
    assert [s.nrmse for s in status] == pytest.approx(nrmse, rel=1e-12)


@pytest.mark.parametrize("save_every", [1, 4])
def test_learner_sigkill_resumes_from_state_file(procs, monitor, tmp_path, save_every):
    """Killed after trial 5: with a save after every trial the file holds next_trial 6; saving every 4th
    it holds 4, and the restarted learner learns 4 and 5 again from the plant's Trial history."""
    from ilc_topics.qos import FEEDFORWARD_SUB_QOS, TRIAL_QOS

    from ilc_msgs.msg import Feedforward, Trial

    ns = "/lag"
    state = str(tmp_path / "learner.npz")
    sub = watch_status(monitor, ns)
    monitor.subscribe(f"{ns}/feedforward", Feedforward, FEEDFORWARD_SUB_QOS)
    monitor.subscribe(f"{ns}/trial", Trial, TRIAL_QOS)
    learner_params = {"model": "lag", "law": "ptype", "state_file": state, "state_save_every": save_every}
    saved_at = 6 if save_every == 1 else 4  # next_trial in the file after trial 5
    learner = start(procs, tmp_path, "learner1", "learner", ns, learner_params)
    monitor.wait_for(lambda: sub.get_publisher_count() > 0, 30, "learner up")
    # trial_period: the kill lands between two trials, not after the whole (fast) run
    start(procs, tmp_path, "plant", "plant", ns, {"plant": "lag", "n_trials": 10, "wait_for_subscribers": 1,
                                                  "trial_period": 0.3, "feedforward_timeout": 60.0})
    monitor.wait_for(lambda: 5 in status_trials(monitor, f"{ns}/learning_status"), 30, "status of trial 5")
    procs.stop(learner, signal.SIGKILL)
    before = {int(m.trial): np.frombuffer(m.input, dtype=np.float64).copy()
              for m in monitor.messages(f"{ns}/feedforward")}
    assert 6 in before  # the feedforward for trial 6 was published before the kill
    n_before = len(monitor.messages(f"{ns}/feedforward"))
    saved = load_state(state)  # what the restarted learner resumes from
    assert int(saved["next_trial"]) == saved_at
    np.testing.assert_array_equal(saved["feedforward"], before[saved_at])

    learner2 = start(procs, tmp_path, "learner2", "learner", ns, learner_params)
    monitor.wait_for(lambda: 9 in status_trials(monitor, f"{ns}/learning_status"), 30, "status of trial 9")
    assert "resumed from" in log_text(tmp_path, "learner2") and f"at trial {saved_at}" in log_text(tmp_path, "learner2")
    # The monitor matches each of the new learner's writers on its own: its feedforward reader may
    # match after the status reader had trial 9, and then gets the writer's transient-local history.
    def restarted_feedforwards():
        return [int(m.trial) for m in monitor.messages(f"{ns}/feedforward")[n_before:]]

    ff_sub = monitor.subs[f"{ns}/feedforward"]
    try:
        monitor.wait_for(lambda: 10 in restarted_feedforwards(), 30, "the restarted learner's feedforward for trial 10")
    except TimeoutError as e:
        raise AssertionError(f"{e}; feedforward writers matched: {ff_sub.get_publisher_count()}; seen: "
                             f"{restarted_feedforwards()}; learner2 log:\n{log_text(tmp_path, 'learner2')}") from e
    after = restarted_feedforwards()
    # What it sees is saved_at..10 (the first republished), or a tail of it if it matched late.
    assert after and after == sorted(set(after)) and set(after) <= set(range(saved_at, 11)) and after[-1] == 10, after
    # The plant saw every trial with the feedforward of that trial; trial 6 ran on the one that
    # the killed learner had published and saved.
    trials = {int(m.trial): m for m in monitor.messages(f"{ns}/trial")}
    assert sorted(trials) == list(range(10))
    assert all(int(m.feedforward_trial) == k and not m.stale for k, m in trials.items() if k > 0)
    np.testing.assert_array_equal(np.frombuffer(trials[6].input, dtype=np.float64), before[6])
    # the statuses are those of one uninterrupted run, equal to offline: trials 0..9 once each, and
    # the relearnt ones (saved_at..5) a second time with the same figures
    status = sorted(monitor.messages(f"{ns}/learning_status"), key=lambda m: m.trial)
    relearnt = list(range(saved_at, 6))
    assert [int(s.trial) for s in status] == sorted(list(range(10)) + relearnt)
    figures = {(int(s.trial), s.nrmse, s.error_rms, s.error_max) for s in status}
    assert len(figures) == 10  # a relearnt trial's status repeats the first one exactly
    assert_matches_offline([{"trial": k, "nrmse": e, "rms": r, "max_abs": m} for k, e, r, m in sorted(figures)],
                           "lag", "ptype", 10)
    assert procs.stop(learner2) == 0
    assert int(load_state(state)["next_trial"]) == 10  # the stop wrote what the last saves lacked
