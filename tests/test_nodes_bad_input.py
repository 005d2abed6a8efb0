"""Bad input to real node processes: rejected with a logged reason, node stays up, nothing
published from the bad data, the last good feedforward stays in force."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from ilc_topics.validation import to_array

from ilc_nodes.graph import node_command, ros_args

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


def start(procs, tmp_path, label, node, ns="", params=None):
    log = open(tmp_path / f"{label}.log", "w")
    p = procs.start(node_command(node) + ros_args(ns, params or {}), stdout=log)
    log.close()
    return p


def lag_trial(k, n=200, output=None, plant="lag"):
    from ilc_msgs.msg import Trial
    from sim_plants.registry import get_setup

    r = get_setup("lag").reference()
    m = Trial()
    m.plant, m.trial, m.sample_time, m.feedforward_trial = plant, k, 1e-3, k
    m.reference = to_array(np.resize(r, n))
    m.input = to_array(np.zeros(n))
    m.output = to_array(np.zeros(n) if output is None else output)
    return m


def test_learner_rejects_bad_trials_and_keeps_running(procs, monitor, tmp_path):
    from ilc_topics.qos import FEEDFORWARD_SUB_QOS, STATUS_QOS, TRIAL_QOS

    from ilc_msgs.msg import Feedforward, LearningStatus, Trial

    learner = start(procs, tmp_path, "learner", "learner", "/lag", {"model": "lag"})
    monitor.subscribe("/lag/feedforward", Feedforward, FEEDFORWARD_SUB_QOS)
    monitor.subscribe("/lag/learning_status", LearningStatus, STATUS_QOS)
    pub = monitor.publisher("/lag/trial", Trial, TRIAL_QOS)
    monitor.wait_for(lambda: len(monitor.messages("/lag/feedforward")) == 1, 30, "initial feedforward")
    monitor.wait_for(lambda: pub.get_subscription_count() > 0, 30, "learner subscribed")
    nan_output = np.zeros(200)
    nan_output[17] = math.nan
    for bad in (lag_trial(0, n=199), lag_trial(0, output=nan_output), lag_trial(0, plant="printhead")):
        pub.publish(bad)
    log = tmp_path / "learner.log"
    monitor.wait_for(lambda: log.read_text().count("rejected") >= 3, 20, "three rejections logged")
    text = log.read_text()
    assert "trial 0 rejected: reference has 199 samples, expected 200" in text
    assert "output has 1 non-finite sample(s), first at k=17" in text
    assert "trial is from plant 'printhead', this learner is for 'lag'" in text
    time.sleep(0.5)
    assert len(monitor.messages("/lag/feedforward")) == 1  # nothing published from bad data
    assert monitor.messages("/lag/learning_status") == []
    assert learner.poll() is None
    pub.publish(lag_trial(0))  # a good trial still works: the node is alive and unchanged
    monitor.wait_for(lambda: len(monitor.messages("/lag/feedforward")) == 2, 20, "feedforward for trial 1")
    ff = monitor.messages("/lag/feedforward")[-1]
    assert ff.trial == 1 and np.all(np.isfinite(np.frombuffer(ff.input)))
    assert [s.trial for s in monitor.messages("/lag/learning_status")] == [0]
    # issue 13 items 1-2: an "already processed" trial (INFO) followed by rejected ones (ERROR), and an
    # implausibly large output (its error metrics would overflow), are logged; the learner stays up and learns on
    huge = np.zeros(200)
    huge[3] = 1e200
    for msg in (lag_trial(0), lag_trial(1, n=199), lag_trial(1, output=huge)):
        pub.publish(msg)
    monitor.wait_for(lambda: log.read_text().count("rejected") >= 5, 20, "two more rejections logged")
    assert "trial 0 already processed" in log.read_text()
    assert "output sample 1e+200 at k=3 exceeds 1e+06 x max|r| = 1e+06: not a plausible measurement" \
        in log.read_text()
    pub.publish(lag_trial(1))
    monitor.wait_for(lambda: len(monitor.messages("/lag/feedforward")) == 3, 20, "feedforward for trial 2")
    assert learner.poll() is None
    assert [s.trial for s in monitor.messages("/lag/learning_status")] == [0, 1]


def test_plant_rejects_bad_feedforward(procs, monitor, tmp_path):
    """Wrong length, a NaN sample, and after its last trial (staying up) a foreign plant's Feedforward: each
    refused with its reason in the log."""
    from ilc_topics.qos import FEEDFORWARD_QOS, TRIAL_QOS

    from ilc_msgs.msg import Feedforward, Trial

    ff_pub = monitor.publisher("/p/feedforward", Feedforward, FEEDFORWARD_QOS)
    bad = Feedforward()
    bad.plant, bad.trial, bad.sample_time, bad.input = "lag", 0, 1e-3, to_array(np.ones(10))
    ff_pub.publish(bad)  # wrong length, delivered to the plant as transient-local history
    plant = start(procs, tmp_path, "plant", "plant", "/p", {"plant": "lag", "n_trials": 2, "feedforward_timeout": 1.0,
                                                            "wait_for_subscribers": 1})
    log = tmp_path / "plant.log"
    monitor.wait_for(lambda: "rejected feedforward for trial 0" in log.read_text(), 30, "rejection logged")
    monitor.subscribe("/p/trial", Trial, TRIAL_QOS)  # the plant starts once it has a subscriber
    monitor.wait_for(lambda: len(monitor.messages("/p/trial")) == 1, 30, "trial 0")
    nan_ff = Feedforward()
    nan_ff.plant, nan_ff.trial, nan_ff.sample_time = "lag", 1, 1e-3
    nan_ff.input = to_array(np.where(np.arange(200) == 3, math.nan, 1.0))
    ff_pub.publish(nan_ff)
    monitor.wait_for(lambda: len(monitor.messages("/p/trial")) == 2, 30, "trial 1")
    text = log.read_text()
    assert "feedforward input has 10 samples, expected 200" in text
    assert "feedforward input has 1 non-finite sample(s), first at k=3" in text
    for msg in monitor.messages("/p/trial"):  # neither bad input was applied
        assert msg.stale and msg.feedforward_trial == -1
        np.testing.assert_array_equal(np.frombuffer(msg.input), np.zeros(200))
    monitor.wait_for(lambda: "2 trials done; staying up" in log.read_text(), 30, "done")
    foreign = Feedforward()
    foreign.plant, foreign.trial, foreign.sample_time, foreign.input = "other", 2, 1e-3, to_array(np.ones(200))
    ff_pub.publish(foreign)  # after the last trial: still judged
    monitor.wait_for(lambda: "rejected feedforward for trial 2: feedforward is for plant 'other'" in log.read_text(),
                     30, "rejection after the last trial")
    assert plant.poll() is None


def test_pulse_server_answers_garbage_with_reasons(procs, monitor, tmp_path):
    from ilc_msgs.srv import DesignPulse

    server = start(procs, tmp_path, "pulse_server", "pulse_server")
    cases = []
    r = DesignPulse.Request()
    r.method = "garbage"
    cases.append(r)
    r = DesignPulse.Request()
    r.method, r.numerator, r.denominator = "nominal", [math.nan, 1.0], [1.0, -0.5, 0.1]
    cases.append(r)
    r = DesignPulse.Request()
    r.method, r.numerator, r.denominator = "robust-pdlf", [0.0, 1.0], [1.0, -0.5]
    r.vertex_count, r.vertex_numerators = 2, [1.0, 2.0, 3.0]
    cases.append(r)
    reasons = ["unknown method 'garbage'", "numerator has non-finite values",
               "vertex_numerators has 3 values, expected vertex_count x 2 = 4"]
    for req, reason in zip(cases, reasons):
        resp = monitor.call(DesignPulse, "/design_pulse", req, timeout=60)
        assert resp.success is False and reason in resp.message, (reason, resp.message)
        assert list(resp.waveform) == []
    assert server.poll() is None
    lines = (tmp_path / "pulse_server.log").read_text().splitlines()
    assert sum("rejected" in x or "refused" in x for x in lines) == len(cases)  # one logged reason per request


def test_incompatible_qos_publishers_are_warned_about_and_the_loop_goes_on(procs, monitor, tmp_path):
    """The plant's Feedforward and the learner's Trial subscriptions are read by their trial threads
    (ilc_topics.thread_reader), which run the subscriptions' QoS event handlers themselves: a best-effort
    publisher gets rclpy's incompatible-QoS warning in the subscriber's log (while its trial thread runs:
unlimited trials here), and the loop runs on."""
    from ilc_topics.qos import STATUS_QOS
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from ilc_msgs.msg import Feedforward, LearningStatus, Trial

    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    monitor.publisher("/q/trial", Trial, best_effort)
    monitor.publisher("/q/feedforward", Feedforward, best_effort)
    monitor.subscribe("/q/learning_status", LearningStatus, STATUS_QOS)
    start(procs, tmp_path, "learner", "learner", "/q", {"model": "lag"})
    start(procs, tmp_path, "plant", "plant", "/q", {"plant": "lag", "wait_for_subscribers": 1, "trial_period": 0.05})
    warning = "offering incompatible QoS. No messages will be received from it. Last incompatible policy: RELIABILITY"
    for node in ("learner", "plant"):
        monitor.wait_for(lambda n=node: warning in (tmp_path / f"{n}.log").read_text(), 30, f"{node}'s QoS warning")
    monitor.wait_for(lambda: len(monitor.messages("/q/learning_status")) >= 3, 30, "3 trials learned")
    trials = [m.trial for m in monitor.messages("/q/learning_status")]
    assert trials == list(range(len(trials)))
