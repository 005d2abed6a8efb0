"""Every plant through ROS with its headline law, and the pulse-design service over a real client.

Each plant test runs `ilc demo --json` (plant node(s), learner(s), trial logger as separate
processes, private ROS_DOMAIN_ID) for a few trials and checks that the errors the learners
report and the logger recorded equal the offline `ilc experiment` numbers of the same seed.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time

import pytest

from ilc_nodes import logview

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


def demo(env, tmp_path, plant, law, trials, *extra):
    log = tmp_path / "demo"
    p = subprocess.run([sys.executable, "-m", "ilc_nodes.cli.main", "demo", "--plant", plant, "--law", law,
                        "--trials", str(trials), "--log", str(log), "--json", *extra],
                       env=env, capture_output=True, text=True, timeout=110)
    assert p.returncode == 0, p.stdout + p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1]), log


def assert_rows_equal_offline(rows, plant, law, trials):
    from sim_plants.experiment import run_experiment

    offline = run_experiment(plant, law, trials, seed=0)["trials"]
    assert [r["trial"] for r in rows] == list(range(trials))
    for got, ref in zip(rows, offline):
        for key in ("nrmse", "rms", "max_abs"):
            assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=0), (plant, got["trial"], key)


def logged_rows(log, topic_prefix):
    info = logview.info(log / "bag")
    assert info["complete"]
    [entry] = [p for p in info["plants"] if p["topic"].startswith(topic_prefix + "/")]
    return entry["trials"]


def test_ejet_ililc_through_ros_equals_offline(ros_env, tmp_path):
    out, log = demo(ros_env, tmp_path, "ejet", "ililc", 2, "--no-pulse-server")
    assert out["error"] == "" and out["law"] == "ililc"
    assert_rows_equal_offline(out["trials"], "ejet", "ililc", 2)
    rows = logged_rows(log, "/ejet")
    assert_rows_equal_offline(rows, "ejet", "ililc", 2)
    assert [r["feedforward_trial"] for r in rows] == [0, 1] and not any(r["stale"] for r in rows)


def test_murd_one_node_per_axis_adaptive_q_equals_offline(ros_env, tmp_path):
    out, log = demo(ros_env, tmp_path, "murd", "adaptive-q", 3, "--no-pulse-server")
    assert out["error"] == ""
    for axis in "xyz":
        rows = sorted((r for r in out["trials"] if r["plant"] == f"murd/{axis}"), key=lambda r: r["trial"])
        assert_rows_equal_offline(rows, f"murd-{axis}", "adaptive-q", 3)
        assert_rows_equal_offline(logged_rows(log, f"/murd/{axis}"), f"murd-{axis}", "adaptive-q", 3)
    topics = {t["topic"] for t in logview.info(log / "bag")["topics"]}
    assert {f"/murd/{a}/{k}" for a in "xyz" for k in ("trial", "feedforward", "learning_status")} <= topics


SLOW_PULSE_LENGTH = 400  # samples: a fir design of ~2.5 s here (the default 48 takes 0.2 s, too short to overlap)


def test_pulse_service_matches_offline_design_and_does_not_block(procs, monitor, tmp_path):
    """A real client's fir design equals the offline design_pulse; a bad request sent while the
    solve runs is answered first (reentrant group, multi-threaded executor)."""
    from ilc_core.pulse.request import PulseRequest, design_pulse
    from ilc_msgs.srv import DesignPulse
    from ilc_nodes.graph import node_command, ros_args

    log = open(tmp_path / "pulse_server.log", "w")
    server = procs.start(node_command("pulse_server") + ros_args(params={"cache": False}), stdout=log)
    log.close()
    done = {}

    def call(label, method):
        req = DesignPulse.Request()
        req.method, req.plant_preset, req.pulse_length = method, "khalate2012", SLOW_PULSE_LENGTH
        done[label] = (monitor.call(DesignPulse, "/design_pulse", req, timeout=90), time.monotonic())

    monitor.call(DesignPulse, "/design_pulse", DesignPulse.Request(method="nope"), timeout=60)  # server is up
    solve = threading.Thread(target=call, args=("fir", "fir"))
    solve.start()
    time.sleep(0.3)
    call("bad", "garbage")
    solve.join(90)
    resp, t_fir = done["fir"]
    bad, t_bad = done["bad"]
    assert t_bad < t_fir and not bad.success and "unknown method 'garbage'" in bad.message

    ref = design_pulse(PulseRequest(method="fir", plant_preset="khalate2012", pulse_length=SLOW_PULSE_LENGTH),
                       cache=False)
    assert resp.success and ref["success"], resp.message
    assert list(resp.waveform) == pytest.approx(ref["waveform"], rel=1e-6, abs=1e-9)
    assert resp.sample_time == ref["sample_time"] and resp.solver_status == ref["solver_status"]
    for key in ("grid_worst_case", "gamma_lower", "nominal_cost", "no_pulse_cost"):
        assert getattr(resp, key) == pytest.approx(ref[key], rel=1e-6), key
    assert list(resp.vertex_costs) == pytest.approx(ref["vertex_costs"], rel=1e-6)
    assert all(math.isfinite(c) for c in resp.vertex_costs)
    assert resp.no_pulse_cost > resp.grid_worst_case and math.isnan(resp.gamma_upper)
    assert server.poll() is None


def test_pulse_request_with_vertices_file_equals_offline_design(procs, ros_env, tmp_path):
    """`ilc pulse request --vertices FILE` sends the preset with its own vertices; the live
    service's answer equals the offline design of the same polytope."""
    import numpy as np

    from ilc_core.pulse.request import PulseRequest, design_pulse
    from ilc_nodes.graph import node_command, ros_args
    from sim_plants.inkjet.channel import vertex_models, vertices

    deltas = 0.5 * vertices()  # a smaller polytope than the preset's
    np.savetxt(tmp_path / "v.csv", deltas, delimiter=",")
    procs.start(node_command("pulse_server") + ros_args(params={"cache": False}), stdout=subprocess.DEVNULL)
    p = subprocess.run([sys.executable, "-m", "ilc_nodes.cli.main", "pulse", "request", "--method", "fir",
                        "--vertices", str(tmp_path / "v.csv"), "--timeout", "90", "--json"],
                       env=ros_env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    vnum, vden = vertex_models(deltas)
    ref = design_pulse(PulseRequest(method="fir", plant_preset="khalate2012", vertex_numerators=vnum.tolist(),
                                    vertex_denominators=vden.tolist()), cache=False)
    assert got["success"] and ref["success"], got["message"]
    preset = design_pulse(PulseRequest(method="fir", plant_preset="khalate2012"), cache=False)
    assert got["grid_worst_case"] < preset["grid_worst_case"]  # the request's vertices were used, not the preset's
    assert got["vertex_costs"] == pytest.approx(ref["vertex_costs"], rel=1e-6)
    assert got["gamma_upper"] is None and got["grid_worst_case"] == pytest.approx(ref["grid_worst_case"], rel=1e-6)
    assert got["waveform"] == pytest.approx(ref["waveform"], rel=1e-6, abs=1e-9)


def test_inkjet_channel_starts_from_designed_pulse_and_learns_as_offline(ros_env, tmp_path):
    """The inkjet channel node takes trial 0's input from the live design_pulse service (fir,
    voltage limit = its 400 V input limit), the norm-optimal learner learns from it; every
    trial equals the same loop run offline on that pulse."""
    import numpy as np

    from ilc_core.metrics import trial_metrics
    from ilc_core.pulse.request import PulseRequest, design_pulse
    from sim_plants.registry import get_setup

    out, log = demo(ros_env, tmp_path, "inkjet", "norm-optimal", 3, "--pulse-method", "fir")
    assert out["error"] == ""
    plant_log = (log / "processes" / "plant_inkjet.log").read_text()
    assert "start-up pulse from /design_pulse (fir)" in plant_log

    pulse = design_pulse(PulseRequest(method="fir", plant_preset="khalate2012", voltage_limit=400.0))
    assert pulse["success"], pulse["message"]
    setup = get_setup("inkjet")
    r = setup.reference()
    truth, law = setup.truth(r, seed=0), setup.make_law("norm-optimal", r)
    u = np.concatenate([pulse["waveform"], np.zeros(r.size - len(pulse["waveform"]))])
    offline = []
    for k in range(3):
        res = truth.run_trial(u)
        offline.append({"trial": k, **trial_metrics(r, res.output)})
        u = law.update(res.input, res.output)

    data = logview.load(log / "bag")
    [trials] = data["trials"].values()
    np.testing.assert_array_equal(np.frombuffer(trials[0].input), np.clip(
        np.concatenate([pulse["waveform"], np.zeros(r.size - len(pulse["waveform"]))]), -400, 400))
    assert trials[0].feedforward_trial == -1 and not trials[0].stale
    assert [m.feedforward_trial for m in trials[1:]] == [1, 2]
    for rows in (out["trials"], logged_rows(log, "/inkjet")):
        assert [x["trial"] for x in rows] == [0, 1, 2]
        for got, ref in zip(rows, offline):
            for key in ("nrmse", "rms", "max_abs"):
                assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=0), (got["trial"], key)
