"""The learner's ~/hold (std_srvs/SetBool) and ~/reset (std_srvs/Trigger) over real ROS calls."""

from __future__ import annotations

import numpy as np
import pytest
from ilc_topics.validation import to_array

from ilc_nodes.graph import node_command, ros_args

pytestmark = [pytest.mark.ros, pytest.mark.timeout(90)]


def zero_trial(k, r):
    from ilc_msgs.msg import Trial

    m = Trial()
    m.plant, m.trial, m.sample_time, m.feedforward_trial = "lag", k, 1e-3, k
    m.reference, m.input, m.output = to_array(r), to_array(np.zeros(r.size)), to_array(np.zeros(r.size))
    return m


def test_learner_hold_and_reset(procs, monitor, tmp_path):
    from ilc_topics.qos import FEEDFORWARD_SUB_QOS, STATUS_QOS, TRIAL_QOS
    from std_srvs.srv import SetBool, Trigger

    from ilc_msgs.msg import Feedforward, LearningStatus, Trial
    from sim_plants.registry import get_setup

    setup = get_setup("lag")
    r = setup.reference()
    learnt = setup.make_law("ptype", r).update(np.zeros(r.size), np.zeros(r.size))  # a fresh law's first step
    assert np.any(learnt != 0)

    log = open(tmp_path / "learner.log", "w")
    procs.start(node_command("learner") + ros_args("/lag", {"model": "lag", "law": "ptype"}), stdout=log)
    log.close()
    monitor.subscribe("/lag/feedforward", Feedforward, FEEDFORWARD_SUB_QOS)
    monitor.subscribe("/lag/learning_status", LearningStatus, STATUS_QOS)
    pub = monitor.publisher("/lag/trial", Trial, TRIAL_QOS)
    ffs = lambda: monitor.messages("/lag/feedforward")  # noqa: E731
    monitor.wait_for(lambda: len(ffs()) == 1 and pub.get_subscription_count() > 0, 30, "learner up")
    initial = np.frombuffer(ffs()[0].input).copy()

    resp = monitor.call(SetBool, "/lag/learner/hold", SetBool.Request(data=True), timeout=20)
    assert resp.success and resp.message == "learning held"
    pub.publish(zero_trial(0, r))
    monitor.wait_for(lambda: len(ffs()) == 2, 20, "feedforward after the held trial")
    status = monitor.messages("/lag/learning_status")[-1]
    assert status.trial == 0 and status.state == LearningStatus.STATE_HELD
    assert ffs()[1].trial == 1
    np.testing.assert_array_equal(np.frombuffer(ffs()[1].input), initial)  # held: no update

    assert monitor.call(SetBool, "/lag/learner/hold", SetBool.Request(data=False), timeout=20).success
    pub.publish(zero_trial(1, r))
    monitor.wait_for(lambda: len(ffs()) == 3, 20, "feedforward after learning resumed")
    assert monitor.messages("/lag/learning_status")[-1].state == LearningStatus.STATE_LEARNING
    np.testing.assert_array_equal(np.frombuffer(ffs()[2].input), learnt)

    resp = monitor.call(Trigger, "/lag/learner/reset", Trigger.Request(), timeout=20)
    assert resp.success and "reset" in resp.message
    monitor.wait_for(lambda: len(ffs()) == 4, 20, "initial input republished by reset")
    assert ffs()[3].trial == 2
    np.testing.assert_array_equal(np.frombuffer(ffs()[3].input), initial)
    pub.publish(zero_trial(2, r))  # a fresh law again: the same first step as before
    monitor.wait_for(lambda: len(ffs()) == 5, 20, "feedforward after reset")
    np.testing.assert_array_equal(np.frombuffer(ffs()[4].input), learnt)


def test_pulse_service_refuses_theorem1_and_reports_certificates(procs, monitor, tmp_path):
    """Through the live design_pulse service: robust-common on the printed polytope is refused with the rate and
    the pointer to robust-pdlf (issue 12); a Lemma 1 design carries nominal_bound, no gamma_upper (NaN), its
    certificate as JSON, costs against the samples; the repeated request is answered from the cache with
    cached = true and the original solve time."""
    import json
    import math

    from ilc_msgs.srv import DesignPulse

    log = open(tmp_path / "pulse_server.log", "w")
    procs.start(node_command("pulse_server"), stdout=log, env={**procs.env, "ILC_CACHE_DIR": str(tmp_path / "cache")})
    log.close()
    refused = monitor.call(DesignPulse, "/design_pulse", DesignPulse.Request(method="robust-common",
                                                                              plant_preset="khalate2012"), timeout=60)
    assert not refused.success and list(refused.waveform) == []
    assert ("Theorem 1 infeasible: the vertex polytope is not quadratically stable (common contraction rate "
            "1.00089 > 1)") in refused.message and "robust-pdlf" in refused.message
    assert json.loads(refused.certificate)["kind"] == "infeasible" and math.isnan(refused.gamma_upper)

    req = DesignPulse.Request(method="nominal", plant_preset="khalate2012", reference_order=2)
    first = monitor.call(DesignPulse, "/design_pulse", req, timeout=60)
    assert first.success and not first.cached and math.isnan(first.gamma_upper)
    assert first.nominal_cost <= first.nominal_bound and len(first.vertex_costs_samples) == 4
    assert json.loads(first.certificate)["kind"] == "nominal" and first.grid_worst_case == first.gamma_lower
    again = monitor.call(DesignPulse, "/design_pulse", req, timeout=60)
    assert again.cached and again.solve_seconds == first.solve_seconds and list(again.waveform) == list(first.waveform)
