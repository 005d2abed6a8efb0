"""Many channels (`ilc demo --fleet K`): the fleet graph, learning on every channel, SIGKILL of a learner host."""

from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml

from ilc_nodes import graph_spec
from ilc_nodes.graph import NODES


@pytest.mark.parametrize("count,parts", [(1, 1), (4, 2), (5, 2), (64, 3), (3, 8)])
def test_groups_partition_the_channels_evenly(count, parts):
    gs = graph_spec.groups(count, parts)
    assert [i for g in gs for i in g] == list(range(count))  # each channel once, in order
    sizes = [len(g) for g in gs]
    assert min(sizes) >= 1 and max(sizes) - min(sizes) <= 1 and len(gs) == min(parts, count)


def test_fleet_graph_gives_every_channel_its_namespace_seed_and_state_file(tmp_path):
    nodes, hosts = graph_spec.fleet_graph(5, "ptype", 7, str(tmp_path), seed=10, processes=2, executor="multi",
                                          threads=3, reference_file="/r.npy")
    learners = [n for n in nodes if n.role == "learner"]
    plants = [n for n in nodes if n.role == "plant"]
    assert [n.role for n in nodes].count("trial_logger") == 1 and len(learners) == len(plants) == 5
    assert [n.namespace for n in learners] == [f"/fleet/c{i:03d}" for i in range(5)]
    assert [n.parameters["seed"] for n in plants] == [10, 11, 12, 13, 14]
    assert len({n.parameters["state_file"] for n in learners}) == 5
    assert all(n.parameters["reference_file"] == "/r.npy" for n in learners + plants)
    for role, exe in (("learner_host", "learners"), ("plant_host", "plants")):
        mine = [h for h in hosts if h.role == role]
        assert exe in NODES and all(h.executable == exe and (h.executor, h.threads) == ("multi", 3) for h in mine)
        assert sorted(ns for h in mine for ns in h.namespaces) == [n.namespace for n in learners]
    document = graph_spec.params_document(nodes)
    assert {f"/fleet/c002/{x}" for x in ("learner", "plant")} <= set(document)
    args = hosts[0].arguments("/p.yaml")
    assert args == ["/fleet/c000", "/fleet/c001", "--executor", "multi", "--threads", "3", "--ros-args",
                    "--params-file", "/p.yaml"]


def test_fleet_graph_refuses_an_empty_fleet(tmp_path):
    with pytest.raises(ValueError, match="at least one channel"):
        graph_spec.fleet_graph(0, "ptype", 5, str(tmp_path))


def ilc(args, env, timeout=150):
    return subprocess.run([sys.executable, "-m", "ilc_nodes.cli.main", *args], env=env, capture_output=True,
                          text=True, timeout=timeout)


def bag_trials(bag) -> dict:
    from ilc_nodes import logview

    return logview.load(bag)["trials"]


def error_rms(msg) -> float:
    """RMS of r - y of one logged Trial, computed here from the samples."""
    return float(np.sqrt(np.mean((np.asarray(msg.reference) - np.asarray(msg.output)) ** 2)))


# One rerun: on Kilted it failed once in 13 runs on 2026-12-24 with its output lost (a later CI-like run
# also failed it, because a stray graph of the author's shared its random domain: since then the domain
# is one nobody uses, ilc_nodes.graph.free_domain_id).
@pytest.mark.ros
@pytest.mark.timeout(180)
@pytest.mark.flaky(reruns=1)
def test_small_fleet_learns_on_every_channel_as_offline_and_logs_every_trial(ros_env, tmp_path):
    from sim_plants.experiment import run_experiment

    log = tmp_path / "fleet"
    p = ilc(["demo", "--fleet", "4", "--fleet-processes", "2", "--trials", "8", "--log", str(log), "--json"], ros_env)
    assert p.returncode == 0, p.stdout + p.stderr
    out = json.loads(p.stdout)
    assert out["error"] == "" and out["restarts"] == [] and len(out["channels"]) == 4
    for i, channel in enumerate(out["channels"]):
        rows = sorted((r for r in out["trials"] if r["plant"] == channel["namespace"]), key=lambda r: r["trial"])
        offline = run_experiment("lag", "ptype", 8, seed=i)["trials"]  # channel i's plant has seed i
        assert [r["trial"] for r in rows] == list(range(8))
        assert [r["nrmse"] for r in rows] == pytest.approx([o["nrmse"] for o in offline], rel=1e-6)
    # one logger, two learner hosts, two plant hosts: five processes for eight nodes
    assert sorted(f.name for f in (log / "processes").iterdir()) == [
        "learners_0.log", "learners_1.log", "plants_0.log", "plants_1.log", "trial_logger.log"]
    trials = bag_trials(log / "bag")
    assert sorted(trials) == [f"/fleet/c{i:03d}/trial" for i in range(4)]
    for topic, msgs in trials.items():
        assert [int(m.trial) for m in msgs] == list(range(8)), topic
        assert not any(m.stale for m in msgs)
        assert error_rms(msgs[-1]) < 1e-2 * error_rms(msgs[0]), topic  # learning, seen in the samples themselves


def children_with(parent: int, *texts: str) -> list[int]:
    """Pids of processes whose parent is ``parent`` and whose command line contains every one of ``texts``."""
    found = []
    for d in pathlib.Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and all(t in cmd for t in texts):
            found.append(int(d.name))
    return found


@pytest.mark.ros
@pytest.mark.timeout(240)
def test_sigkill_of_a_learner_host_leaves_the_others_learning_and_its_channels_resume(ros_env, tmp_path, monitor):
    from ilc_topics.qos import STATUS_QOS

    from ilc_msgs.msg import LearningStatus

    trials, log = 60, tmp_path / "fleet"
    for i in range(4):
        monitor.subscribe(f"/fleet/c{i:03d}/learning_status", LearningStatus, STATUS_QOS)
    demo = subprocess.Popen([sys.executable, "-m", "ilc_nodes.cli.main", "demo", "--fleet", "4", "--fleet-processes",
                             "2", "--trials", str(trials), "--trial-period", "0.1", "--log", str(log), "--json"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        def latest(i):
            msgs = monitor.messages(f"/fleet/c{i:03d}/learning_status")
            return max((int(m.trial) for m in msgs), default=-1)

        monitor.wait_for(lambda: latest(2) >= 15 or demo.poll() is not None, 120, "trial 15 on /fleet/c002")
        assert demo.poll() is None, demo.communicate()
        (victim,) = children_with(demo.pid, "learners", "/fleet/c002")  # learners 1 hosts c002 and c003
        killed_at = {i: latest(i) for i in range(4)}
        os.kill(victim, signal.SIGKILL)
        monitor.wait_for(lambda: latest(2) > killed_at[2] + 1, 60, "the restarted host's statuses on /fleet/c002")
        during = latest(0)  # the other host's channel went on meanwhile
        stdout, stderr = demo.communicate(timeout=150)
    finally:
        if demo.poll() is None:
            os.killpg(demo.pid, signal.SIGINT)
            demo.wait(30)
    assert demo.returncode == 0, stdout + stderr
    assert during > killed_at[0] + 3, (killed_at, during)
    out = json.loads(stdout)
    assert out["restarts"] == [{"host": "learners 1", "signal": 9, "namespaces": ["/fleet/c002", "/fleet/c003"]}]
    assert all(c["last_trial"] == trials - 1 for c in out["channels"])
    restarted = (log / "processes" / "learners_1_restart_1.log").read_text()
    assert "learner host: 2 learners (/fleet/c002 .. /fleet/c003)" in restarted
    for c in ("c002", "c003"):
        assert any(f"[fleet.{c}.learner]" in line and "resumed from" in line for line in restarted.splitlines())
    trials_logged = bag_trials(log / "bag")
    for i in range(4):
        msgs = trials_logged[f"/fleet/c{i:03d}/trial"]
        assert [int(m.trial) for m in msgs] == list(range(trials))
        if i < 2:  # the other host's channels never waited for a feedforward
            assert not any(m.stale for m in msgs)
    for i in (2, 3):
        msgs = trials_logged[f"/fleet/c{i:03d}/trial"]
        after = [m for m in msgs if int(m.trial) > killed_at[i] + 1]
        # resumed from the state file: the error stays at the learned level, it does not restart from trial 0's
        assert max(error_rms(m) for m in after) < 1e-2 * error_rms(msgs[0])
    statuses = {i: monitor.messages(f"/fleet/c{i:03d}/learning_status") for i in range(4)}
    assert all(max(int(m.trial) for m in statuses[i]) == trials - 1 for i in range(4))
    state = yaml.safe_load((log / "fleet.yaml").read_text())["/fleet/c002/learner"]["ros__parameters"]["state_file"]
    assert pathlib.Path(state).is_file()


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_fleet_bad_options_are_one_line_errors(ros_env, tmp_path):
    for args, text in ((["--fleet", "-2"], "--fleet must be >= 1"),
                       (["--fleet", "2", "--fleet-processes", "-1"], "--fleet-processes must be >= 1"),
                       (["--fleet", "2", "--reference", str(tmp_path / "none.npy")], "no such file"),
                       (["--fleet", "2", "--plant", "nope"], "not available"),
                       (["--fleet", "2", "--law", "ililc"], "ililc")):
        p = ilc(["demo", *args, "--log", str(tmp_path / "x")], ros_env, timeout=60)
        assert p.returncode != 0 and text in p.stderr and "Traceback" not in p.stderr, (args, p.stderr)


@pytest.mark.ros
@pytest.mark.timeout(120)
@pytest.mark.parametrize("host, node, params, text", [
    ("learners", "learner", {"model": "nope"}, "nope"),
    ("plants", "plant", {"trial_period": -1.0}, "trial_period"),
])
def test_a_bad_node_of_a_host_is_a_one_line_start_up_error(ros_env, tmp_path, host, node, params, text):
    from ilc_nodes.graph import node_command

    file = tmp_path / "fleet.yaml"
    file.write_text(yaml.safe_dump({f"/fleet/c001/{node}": {"ros__parameters": params}}))
    p = subprocess.run(node_command(host) + ["/fleet/c000", "/fleet/c001", "--ros-args", "--params-file", str(file)],
                       env=ros_env, capture_output=True, text=True, timeout=90)
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.strip().splitlines()[-1].startswith(f"{host}: /fleet/c001: ") and text in p.stderr, p.stderr
