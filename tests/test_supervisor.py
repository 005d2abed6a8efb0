"""Divergence guard (ilc_core.supervisor) and the learner's ROS-free core (ilc_nodes.learning)."""

from __future__ import annotations

import numpy as np
import pytest

from ilc_core.law import LawError
from ilc_core.supervisor import STATE_CONVERGED, STATE_DIVERGING, STATE_HELD, STATE_LEARNING, Supervisor
from ilc_nodes.learning import LearnerCore, load_problem


def feed(sup, errors):
    return [sup.observe(k, np.full(3, float(k)), e) for k, e in enumerate(errors)]


def test_learning_then_converged():
    d = feed(Supervisor(converge_tolerance=1e-3, converge_patience=2), [1.0, 0.5, 0.2, 0.2, 0.2, 0.2])
    assert [x.state for x in d[:4]] == [STATE_LEARNING] * 4
    assert d[4].state == STATE_CONVERGED and d[4].learn


def test_growth_rolls_back_to_best_and_latches():
    sup = Supervisor(patience=3, growth_tolerance=0.5)
    d = feed(sup, [1.0, 0.1, 0.12, 0.14, 0.2, 0.1])
    assert [x.state for x in d[:4]] == [STATE_LEARNING] * 4  # 3 growths but within 50 % of best
    assert d[4].state == STATE_DIVERGING and not d[4].learn
    np.testing.assert_array_equal(d[4].feedforward, np.full(3, 1.0))  # input of the best trial (1)
    assert "rolled back" in d[4].message and "trial 1" in d[4].message
    assert d[5].state == STATE_DIVERGING  # latched until reset
    sup.reset()
    assert sup.observe(0, np.zeros(3), 1.0).state == STATE_LEARNING


def test_noise_does_not_trigger_guard():
    rng = np.random.default_rng(1)
    d = feed(Supervisor(growth_tolerance=1.0), 1e-3 * (1 + 0.3 * rng.random(200)))
    assert all(x.state != STATE_DIVERGING for x in d)


def test_hold_and_disabled_guard():
    sup = Supervisor()
    sup.hold(True)
    assert sup.observe(0, np.zeros(2), 1.0).state == STATE_HELD
    off = Supervisor(enabled=False, patience=1, growth_tolerance=0.0)
    assert all(x.learn for x in feed(off, [1, 2, 4, 8]))


def test_state_round_trip_and_bad_error():
    sup = Supervisor(patience=2, growth_tolerance=0.0)
    feed(sup, [1.0, 0.5, 0.6])
    other = Supervisor(patience=2, growth_tolerance=0.0)
    other.set_state(sup.get_state())
    assert other.observe(3, np.zeros(3), 0.7).state == sup.observe(3, np.zeros(3), 0.7).state == STATE_DIVERGING
    with pytest.raises(ValueError):
        sup.observe(4, np.zeros(3), float("nan"))


def test_learner_core_persists_and_resumes(tmp_path):
    state = tmp_path / "s.npz"
    core = LearnerCore(load_problem("lag"), "ptype", state_file=str(state))
    from sim_plants.registry import get_setup

    setup = get_setup("lag")
    truth = setup.truth(core.reference, seed=0)
    for k in range(3):
        res = truth.run_trial(core.feedforward)
        out = core.process(k, "lag", 1e-3, core.reference, res.input, res.output)
        assert out.accepted and out.feedforward_trial == k + 1
    again = LearnerCore(load_problem("lag"), "ptype", state_file=str(state))
    assert again.resumed and again.next_trial == 3
    np.testing.assert_array_equal(again.feedforward, core.feedforward)
    assert not again.process(2, "lag", 1e-3, core.reference, res.input, res.output).accepted  # duplicate
    with pytest.raises(ValueError, match="is for lag/ptype"):
        LearnerCore(load_problem("lag"), "none", state_file=str(state))


def test_learner_core_failed_update_keeps_last_good_feedforward(monkeypatch):
    core = LearnerCore(load_problem("lag"), "ptype")
    good = core.feedforward.copy()

    def boom(u, y):
        raise LawError("solver failed")

    monkeypatch.setattr(core.law, "update", boom)
    out = core.process(0, "lag", 1e-3, core.reference, np.zeros(200), np.zeros(200))
    assert out.accepted and out.state == STATE_HELD and "solver failed" in out.message
    np.testing.assert_array_equal(out.feedforward, good)


def test_learner_core_max_input():
    core = LearnerCore(load_problem("lag"), "ptype", options={"gain": 100.0}, max_input=0.5)
    out = core.process(0, "lag", 1e-3, core.reference, np.zeros(200), np.zeros(200))
    assert np.max(np.abs(out.feedforward)) == 0.5


def test_learner_core_reports_the_laws_own_message():
    """An adaptive-Q switch (accepted or refused) reaches LearningStatus.message."""
    core = LearnerCore(load_problem("murd-x"), "adaptive-q", options={"dwell": 2})
    from sim_plants.registry import get_setup

    truth = get_setup("murd-x").truth(core.reference, seed=0)
    messages = []
    for k in range(4):
        res = truth.run_trial(core.feedforward)
        messages.append(core.process(k, "murd-x", 1e-3, core.reference, res.input, res.output).message)
    switched = [m for m in messages if "Q switch" in m]
    assert switched and all(m == "" for m in messages if m not in switched), messages
    assert len(switched) == len(set(switched))  # each switch reported once


def test_state_saved_every_n_trials_resumes_to_the_uninterrupted_feedforward(tmp_path):
    """save_every = 4: after trials 0..5 the file holds next_trial 4; a learner restarted from it, given
    the redelivered history 0..5 (0..3 recognised as processed, 4 and 5 learnt again), publishes the
    same feedforward for trial 6 as the uninterrupted learner, bit for bit."""
    from ilc_core.persist import load_state
    from sim_plants.registry import get_setup

    state = tmp_path / "s.npz"
    core = LearnerCore(load_problem("lag"), "ptype", state_file=str(state), save_every=4)
    truth = get_setup("lag").truth(core.reference, seed=0)
    sent = []  # (index, input, output, header stamp [ns]) of each trial, as a plant's history holds them
    for k in range(6):
        res = truth.run_trial(core.feedforward)
        sent.append((k, res.input, res.output, 1000 + k))
        out = core.process(k, "lag", 1e-3, core.reference, res.input, res.output, stamp_ns=1000 + k)
        assert out.accepted and out.save_error == ""
    assert load_state(state)["next_trial"] == 4 and core.unsaved == 2

    again = LearnerCore(load_problem("lag"), "ptype", state_file=str(state), save_every=4)
    assert again.resumed and again.next_trial == 4
    outs = [again.process(k, "lag", 1e-3, again.reference, u, y, stamp_ns=s) for k, u, y, s in sent]
    assert [o.accepted for o in outs] == [False] * 4 + [True] * 2 and all(o.duplicate for o in outs[:4])
    assert again.next_trial == 6
    np.testing.assert_array_equal(again.feedforward, core.feedforward)

    assert core.flush() == "" and load_state(state)["next_trial"] == 6 and core.flush() == ""  # a stop writes it
    with pytest.raises(ValueError, match=r"save_every must be in \[1, 10\]"):
        LearnerCore(load_problem("lag"), "ptype", save_every=11)
