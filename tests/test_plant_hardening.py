"""Plant node hardening (issue 13 items 6, 7, 8, 14) with real processes, random ROS_DOMAIN_ID.

- a forged Feedforward with a huge trial index is refused, never becomes the fallback input and
  does not discard the genuine input pending for the next trial; a second publisher is named;
- a plant killed mid-run and restarted resynchronises with the learner's latest Feedforward;
- every bad parameter is one line `plant: ...` and exit status 1; a simulation failure in the
  trial thread ends the node (ERROR, exit 1); SIGINT / SIGTERM mid-run are quiet; n_trials ends
  the node with exit_when_done;
- a stop waits until every subscriber acknowledged the trials published (a SIGSTOPped logger
  still gets them after SIGCONT), at most 5 s, then says which topic some subscriber may lack.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import numpy as np
import pytest
from ilc_topics.validation import to_array

from ilc_nodes.graph import node_command, ros_args

pytestmark = [pytest.mark.ros, pytest.mark.timeout(150)]
FORGED = 2**31 - 1


def start(procs, tmp_path, label, node, ns="", params=None):
    log = open(tmp_path / f"{label}.log", "w")
    p = procs.start(node_command(node) + ros_args(ns, params or {}), stdout=log)
    log.close()
    return p


def log_text(tmp_path, label) -> str:
    return (tmp_path / f"{label}.log").read_text()


def lag_feedforward(trial: int, u: np.ndarray):
    from ilc_msgs.msg import Feedforward

    m = Feedforward()
    m.plant, m.trial, m.law, m.sample_time, m.input = "lag", trial, "forged", 1e-3, to_array(u)
    return m


def watch(monitor, ns):
    from ilc_topics.qos import STATUS_QOS, TRIAL_QOS

    from ilc_msgs.msg import LearningStatus, Trial

    monitor.subscribe(f"{ns}/trial", Trial, TRIAL_QOS)
    return monitor.subscribe(f"{ns}/learning_status", LearningStatus, STATUS_QOS)


def trials(monitor, ns) -> dict:
    return {int(m.trial): m for m in monitor.messages(f"{ns}/trial")}


def applied(msg) -> np.ndarray:
    return np.frombuffer(msg.input, dtype=np.float64)


def test_forged_trial_index_is_refused_and_never_the_fallback(procs, monitor, tmp_path):
    from ilc_topics.qos import FEEDFORWARD_QOS

    from ilc_msgs.msg import Feedforward

    ns = "/forge"
    status = watch(monitor, ns)
    learner = start(procs, tmp_path, "learner", "learner", ns, {"model": "lag", "law": "ptype"})
    monitor.wait_for(lambda: status.get_publisher_count() > 0, 60, "learner up")
    # trial_period 0.8 s: the learner's input for the next trial waits in the plant while the forgery comes
    plant = start(procs, tmp_path, "plant", "plant", ns, {"plant": "lag", "trial_period": 0.8,
                                                          "feedforward_timeout": 0.5, "wait_for_subscribers": 2})
    monitor.wait_for(lambda: 2 in trials(monitor, ns), 60, "trial 2")
    forged_u = np.full(200, 4.0)  # valid: right plant, length, sample time, finite, inside the limits
    monitor.publisher(f"{ns}/feedforward", Feedforward, FEEDFORWARD_QOS).publish(lag_feedforward(FORGED, forged_u))
    monitor.wait_for(lambda: f"rejected feedforward for trial {FORGED}" in log_text(tmp_path, "plant"), 20,
                     "forgery refused")
    forged_at = max(trials(monitor, ns))
    monitor.wait_for(lambda: forged_at + 2 in trials(monitor, ns), 20, "two trials after the forgery")
    assert "trial index 2147483647 is more than 3 trial(s) ahead of this plant" in log_text(tmp_path, "plant")
    monitor.wait_for(lambda: f"2 publishers of {ns}/feedforward: {ns}/learner, /test_monitor"
                     in log_text(tmp_path, "plant"), 10, "second publisher named")
    last_live = max(trials(monitor, ns))  # a stopping learner answers no more trials (it delivers, then exits)
    procs.stop(learner)
    monitor.wait_for(lambda: last_live + 3 in trials(monitor, ns), 20, "stale trials without the learner")

    got = trials(monitor, ns)
    assert plant.poll() is None
    live = [got[k] for k in range(forged_at + 3)]
    # the genuine input pending for the trial after the forgery was kept: every trial ran its own input
    assert all(m.feedforward_trial == m.trial and not m.stale for m in live), \
        [(m.trial, m.feedforward_trial, m.stale) for m in live]
    stale = [m for k, m in sorted(got.items()) if m.stale]
    assert stale and all(m.trial > last_live for m in stale)
    genuine = max(m.feedforward_trial for m in got.values() if not m.stale)
    for m in stale:  # the fallback is the newest genuine input, never the forged one
        assert m.feedforward_trial == genuine
        np.testing.assert_array_equal(applied(m), applied(got[genuine]))
    assert not any(np.array_equal(applied(m), forged_u) for m in got.values())


def test_restarted_plant_resynchronises_with_the_learner(procs, monitor, tmp_path):
    ns = "/resync"
    status = watch(monitor, ns)
    start(procs, tmp_path, "learner", "learner", ns, {"model": "lag", "law": "ptype"})
    monitor.wait_for(lambda: status.get_publisher_count() > 0, 60, "learner up")
    params = {"plant": "lag", "trial_period": 0.2, "feedforward_timeout": 5.0, "wait_for_subscribers": 2}
    first = start(procs, tmp_path, "plant1", "plant", ns, params)
    monitor.wait_for(lambda: 5 in trials(monitor, ns), 60, "trial 5")
    procs.stop(first, signal.SIGKILL)
    before = max(trials(monitor, ns))
    statuses_before = len(monitor.messages(f"{ns}/learning_status"))
    start(procs, tmp_path, "plant2", "plant", ns, params)
    monitor.wait_for(lambda: before + 6 in trials(monitor, ns), 60, "six trials of the restarted plant")

    got = trials(monitor, ns)
    indices = [int(m.trial) for m in monitor.messages(f"{ns}/trial")]
    assert sorted(k for k in indices if k <= before + 6) == list(range(before + 7))  # none repeated, none skipped
    after = [got[k] for k in range(before + 1, before + 7)]
    assert all(m.feedforward_trial == m.trial and not m.stale for m in after)  # none waited the 5 s timeout
    status = {int(s.trial): s.nrmse for s in monitor.messages(f"{ns}/learning_status")[statuses_before:]}
    assert set(range(before + 1, before + 6)) <= set(status)  # the learner learns from every new trial
    nrmse = [status[k] for k in sorted(status)]
    assert all(b < a for a, b in zip(nrmse, nrmse[1:])), nrmse
    assert "already processed" not in log_text(tmp_path, "learner")
    assert f"first trial {before + 1} (resynchronised with the latest Feedforward after" in log_text(tmp_path, "plant2")


def test_resynchronisation_refuses_disagreeing_publishers(procs, monitor, tmp_path):
    from ilc_topics.qos import FEEDFORWARD_QOS

    from ilc_msgs.msg import Feedforward

    ns = "/twice"
    status = watch(monitor, ns)
    start(procs, tmp_path, "learner", "learner", ns, {"model": "lag", "law": "ptype"})
    monitor.wait_for(lambda: status.get_publisher_count() > 0, 60, "learner up")
    monitor.publisher(f"{ns}/feedforward", Feedforward, FEEDFORWARD_QOS).publish(lag_feedforward(7, np.zeros(200)))
    plant = start(procs, tmp_path, "plant", "plant", ns, {"plant": "lag", "wait_for_subscribers": 2})
    assert plant.wait(60) == 1
    text = log_text(tmp_path, "plant")
    assert "cannot resynchronise" in text and "announce trials 0, 7" in text and "Traceback" not in text
    assert trials(monitor, ns) == {}


BAD = [  # (executable, -p arguments as typed on a command line, the start of the expected line)
    ("plant", ["feedforward_timeout:=.nan"], "parameter feedforward_timeout: NaN is not allowed"),
    ("plant", ["feedforward_timeout:=0.0"], "parameter feedforward_timeout: 0.0 is out of range (> 0"),
    ("plant", ["feedforward_timeout:=.inf"], "parameter feedforward_timeout: inf is out of range"),
    ("printhead", ["model_error:=1e9"], "parameter model_error: 1000000000.0 is out of range (> -1, <= 1"),
    ("plant", ["n_trials:=-1"], "parameter n_trials: -1 is out of range (>= 0)"),
    ("plant", ["trial_period:=-0.5"], "parameter trial_period: -0.5 is out of range (>= 0"),
    ("plant", ["wait_for_subscribers:=-1"], "parameter wait_for_subscribers: -1 is out of range (>= 0)"),
    ("plant", ["input_min:=1.0", "input_max:=-1.0"], "parameters input_min, input_max: the input limits (1, -1)"),
    ("plant", ["start_trial:=-2"], "parameter start_trial: -2 is out of range (>= -1)"),
    ("plant", ["seed:=abc"], "parameter seed: expected an integer, got str 'abc'"),
    ("plant", ["n_trials:=2.5"], "parameter n_trials: expected an integer, got float 2.5"),
    ("plant", ["plant:=nope"], "parameter plant: 'nope' is not one of"),
    ("plant", ["modle:=lag"], "unknown parameter modle for node plant"),
    ("plant", ["model_file:=/no/such/file.yaml"], "/no/such/file.yaml: file: cannot be read"),
    ("murd", ["axis:=w"], "parameter axis: 'w' is not one of 'x', 'y', 'z'"),
    ("inkjet_channel", ["pulse_method:=bogus"], "parameter pulse_method: 'bogus' is not one of"),
    ("inkjet_channel", ["pulse_method:=fir", "pulse_length:=801"], "parameter pulse_length: 801 samples"),
    ("inkjet_channel", ["pulse_length:=-1"], "parameter pulse_length: -1 is out of range (>= 0)"),
    ("inkjet_channel", ["pulse_timeout:=0.0"], "parameter pulse_timeout: 0.0 is out of range (> 0"),
]


@pytest.mark.parametrize("exe, params, message", BAD, ids=[f"{e}-{'-'.join(p)}" for e, p, _ in BAD])
def test_bad_parameter_is_one_line_and_exit_1(ros_env, exe, params, message):
    args = node_command(exe) + ["--ros-args"] + [x for p in params for x in ("-p", p)]
    p = subprocess.run(args, env=ros_env, capture_output=True, text=True, timeout=60)
    ours = [line for line in p.stderr.splitlines() if line.startswith(f"{exe}: ")]
    assert p.returncode == 1 and len(ours) == 1, p.stdout + p.stderr
    assert ours[0].startswith(f"{exe}: {message}"), ours[0]
    assert "Traceback" not in p.stdout + p.stderr


def test_simulation_failure_in_the_trial_thread_ends_the_node(procs, monitor, tmp_path):
    """A valid input that drives the cart-pendulum out of its model's range (checked offline first)
    stops the trial thread: the node logs ERROR and exits 1 instead of idling."""
    from ilc_topics.qos import FEEDFORWARD_QOS, TRIAL_QOS

    from ilc_msgs.msg import Feedforward, Trial
    from sim_plants.registry import get_setup

    setup = get_setup("cart-pendulum")
    r = setup.reference()
    u = np.full(r.size, 0.5 * setup.truth(r).input_limits[1])
    with pytest.raises(ValueError, match="left the valid range"):
        setup.truth(r, model_error=0.5).run_trial(u)
    ff = Feedforward()
    ff.plant, ff.trial, ff.sample_time, ff.input = "cart-pendulum", 0, setup.sample_time, to_array(u)
    monitor.publisher("/cp/feedforward", Feedforward, FEEDFORWARD_QOS).publish(ff)
    monitor.subscribe("/cp/trial", Trial, TRIAL_QOS)
    plant = start(procs, tmp_path, "plant", "plant", "/cp", {"plant": "cart-pendulum", "model_error": 0.5})
    assert plant.wait(60) == 1, log_text(tmp_path, "plant")
    text = log_text(tmp_path, "plant")
    assert "first trial 0 (resynchronised with the latest Feedforward after" in text
    [line] = [ln for ln in text.splitlines() if "trial loop stopped" in ln]
    assert line.startswith("[ERROR]") and "left the valid range" in line
    assert "Traceback" not in text and "FATAL" not in text
    assert monitor.messages("/cp/trial") == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_normal_stop_mid_run_is_quiet(procs, monitor, tmp_path, sig):
    from ilc_topics.qos import TRIAL_QOS

    from ilc_msgs.msg import Trial

    monitor.subscribe("/quiet/trial", Trial, TRIAL_QOS)
    # no learner, a 1 ms timeout: the trial thread spends its time in the 20 ms printhead simulation and
    # publishes after it, so the signal lands in a trial (it used to publish on the shut-down context: FATAL)
    plant = start(procs, tmp_path, "plant", "printhead", "/quiet", {"feedforward_timeout": 0.001})
    monitor.wait_for(lambda: len(monitor.messages("/quiet/trial")) >= 20, 60, "20 trials")
    assert procs.stop(plant, sig) == 0
    text = log_text(tmp_path, "plant")
    assert "FATAL" not in text and "Traceback" not in text and "ERROR" not in text, text


def test_n_trials_then_exit_or_stay_up(procs, monitor, tmp_path):
    from ilc_topics.qos import TRIAL_QOS

    from ilc_msgs.msg import Trial

    for ns in ("/done", "/stay"):
        monitor.subscribe(f"{ns}/trial", Trial, TRIAL_QOS)
    base = {"plant": "lag", "n_trials": 3, "feedforward_timeout": 0.05}
    done = start(procs, tmp_path, "done", "plant", "/done", {**base, "exit_when_done": True})
    stay = start(procs, tmp_path, "stay", "plant", "/stay", base)
    assert done.wait(60) == 0, log_text(tmp_path, "done")
    assert [int(m.trial) for m in monitor.messages("/done/trial")] == [0, 1, 2]
    assert "3 trials done; exiting" in log_text(tmp_path, "done")
    monitor.wait_for(lambda: "3 trials done; staying up" in log_text(tmp_path, "stay"), 30, "stay-up line")
    assert stay.poll() is None and [int(m.trial) for m in monitor.messages("/stay/trial")] == [0, 1, 2]
    assert procs.stop(stay) == 0


def stalled_logger_and_plant(procs, monitor, tmp_path, ns):
    """A trial logger, a plant publishing to it (no learner: stale trials every 0.1 s), and the logger
    SIGSTOPped with trials published after it; the logger and the plant processes."""
    from ilc_topics.qos import TRIAL_QOS

    from ilc_msgs.msg import Trial

    monitor.subscribe(f"{ns}/trial", Trial, TRIAL_QOS)
    logger = start(procs, tmp_path, "logger", "trial_logger", "", {"output": str(tmp_path / "bag")})
    plant = start(procs, tmp_path, "plant", "plant", ns, {"plant": "lag", "trial_period": 0.1,
                                                          "feedforward_timeout": 0.05, "wait_for_subscribers": 2})
    monitor.wait_for(lambda: len(monitor.messages(f"{ns}/trial")) >= 5, 60, "5 trials")
    os.kill(logger.pid, signal.SIGSTOP)
    time.sleep(0.35)  # ~3 trials the logger cannot acknowledge (fewer than the 10 the AckWindow lets go)
    os.killpg(plant.pid, signal.SIGINT)
    return logger, plant


def test_a_stop_delivers_the_trials_a_stalled_subscriber_lacks(procs, monitor, tmp_path):
    """The plant used to exit at once on SIGINT: a logger that had not acknowledged the last trials
    lost them (a SIGTERMed `ilc demo` had a bag without trials, the logger matched late)."""
    from ilc_nodes import logview

    logger, plant = stalled_logger_and_plant(procs, monitor, tmp_path, "/deliver")
    # a plant that does not wait is gone within ~0.1 s; the resumed logger acknowledges at the latest with the
    # writer's next heartbeat (Fast DDS: 3 s), so the stall leaves that much of the 5 s
    time.sleep(0.6)
    assert plant.poll() is None, log_text(tmp_path, "plant")  # waiting for the logger's acknowledgements
    os.kill(logger.pid, signal.SIGCONT)
    assert plant.wait(10) == 0
    assert "not every subscriber" not in log_text(tmp_path, "plant")
    published = {int(m.trial) for m in monitor.messages("/deliver/trial")}
    assert procs.stop(logger) == 0
    logged = {int(m.trial) for m in logview.load(tmp_path / "bag")["trials"]["/deliver/trial"]}
    assert published and published == logged, sorted(published ^ logged)


def test_a_stop_gives_up_on_a_subscriber_after_5_s(procs, monitor, tmp_path):
    from ilc_topics.qos import STOP_DELIVERY_TIMEOUT

    logger, plant = stalled_logger_and_plant(procs, monitor, tmp_path, "/gives_up")
    t0 = time.monotonic()
    assert plant.wait(STOP_DELIVERY_TIMEOUT + 5) == 0
    waited = time.monotonic() - t0
    os.kill(logger.pid, signal.SIGCONT)
    assert STOP_DELIVERY_TIMEOUT - 0.5 < waited < STOP_DELIVERY_TIMEOUT + 3, waited
    [line] = [ln for ln in log_text(tmp_path, "plant").splitlines() if "not every subscriber" in ln]
    assert line.startswith("[WARN]") and "/gives_up/trial" in line and "within 5 s" in line, line
