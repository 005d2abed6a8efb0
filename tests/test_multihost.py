"""Several hosts over real DDS: plant, learner and trial logger each in its own network namespace,
joined by veth pairs on a private bridge (tests/ros_support/netns.py; CI runs as root).

Every participant uses a Fast DDS profile with UDPv4 only (namespaces share /dev/shm, so shared
memory would otherwise be allowed), and the test checks on the veth byte counters (`ip -s link`) that
every trial's samples crossed the bridge. Learning must go through exactly as offline (same NRMSE per
trial), the bag must hold every trial, and an observer in another namespace (`ilc monitor --json`)
must receive each LearningStatus. The same once more with a Fast DDS discovery server.

Namespaces that cannot be created fail the test (NetnsError), they never skip it.
"""

from __future__ import annotations

import json
import pathlib
import signal
import subprocess
import sys

import numpy as np
import pytest
from conftest import JAZZY_DISCOVERY_SERVER
from ros_support.netns import Lan, list_namespaces, remove_stale, udp_only_env

from ilc_nodes import logview
from ilc_nodes.graph import free_domain_id, node_command, ros_args

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]

NS = "/lag"
TRIALS = 10
TILES = 25          # the lag reference repeated: N = 5000 samples, 120 kB of samples per Trial
DS_PORT = 11811
ILC = pathlib.Path(__file__).resolve().parents[1] / "ilc"
TOPICS = [f"{NS}/trial", f"{NS}/feedforward", f"{NS}/learning_status"]


@pytest.fixture
def lan():
    """plant / learner / logger hosts; a crashed earlier run's namespaces are removed first."""
    remove_stale()
    with Lan(["plant", "learner", "logger"]) as net:
        yield net
    assert not [n for n in list_namespaces() if n.startswith(net.base)], "namespaces left behind"


@pytest.fixture
def reference_file(tmp_path):
    from sim_plants.registry import get_setup

    path = tmp_path / "reference.npy"
    np.save(path, np.tile(get_setup("lag").reference(), TILES))
    return path


def net_env(ros_env, tmp_path, discovery_server: str = "") -> dict:
    """Environment of every process of the graph: subnet discovery (multicast inside the private bridge,
    or the discovery server), UDP only, a random domain."""
    env = udp_only_env(ros_env, tmp_path)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["ROS_DOMAIN_ID"] = str(free_domain_id())
    if discovery_server:
        env["ROS_DISCOVERY_SERVER"] = discovery_server
    return env


def start_in(procs, lan, host, argv, env, tmp_path, label):
    """Start ``argv`` on ``host``, output to tmp_path/<label>.log."""
    with open(tmp_path / f"{label}.log", "w") as out:
        p = procs.start(lan.prefix_command(host) + argv, env=env, stdout=out)
    p.label = label
    return p


def log_text(tmp_path, label) -> str:
    path = tmp_path / f"{label}.log"
    return path.read_text() if path.exists() else ""


def monitor_argv(count: int, timeout: float) -> list[str]:
    return [sys.executable, "-m", "ilc_nodes.cli.main", "monitor", NS, "--json", "--count", str(count),
            "--timeout", str(timeout)]


def run_graph(procs, lan, env, tmp_path, reference_file, logger_env=None, extra_observer=None) -> dict:
    """Logger on host logger (``env`` updated with ``logger_env``), learner on host learner, plant and the
    observer on host plant; returns the observer's rows, the bag summary and the eth0 counter increments
    per host.

    The logger is given its topics: with topic discovery (its default) it subscribes when it sees a topic,
    and a fast learner's first feedforwards (depth 1) can be gone by then on any network."""
    before = {h: lan.counters(h) for h in lan.hosts}
    ref = str(reference_file)
    logger_params = {"output": str(tmp_path / "bag"), "flush_period": 0.2, "topics": TOPICS}
    logger = start_in(procs, lan, "logger", node_command("trial_logger") + ros_args("", logger_params),
                      {**env, **(logger_env or {})}, tmp_path, "logger")
    learner = start_in(procs, lan, "learner", node_command("learner") + ros_args(
        NS, {"model": "lag", "law": "ptype", "reference_file": ref}), env, tmp_path, "learner")
    observer = procs.start(lan.prefix_command("plant") + monitor_argv(TRIALS, 90), env=env,
                           stderr=open(tmp_path / "observer.err", "w"))
    plant = start_in(procs, lan, "plant", node_command("plant") + ros_args(
        NS, {"plant": "lag", "reference_file": ref, "n_trials": TRIALS, "wait_for_subscribers": 2,
             "feedforward_timeout": 30.0}), env, tmp_path, "plant")
    if extra_observer is not None:
        extra_observer()
    try:
        out, _ = observer.communicate(timeout=150)
    except subprocess.TimeoutExpired as exc:
        raise AssertionError("observer: no status of every trial; logs:\n" + "\n".join(
            f"--- {p.label}\n{log_text(tmp_path, p.label)[-1500:]}" for p in (plant, learner, logger))) from exc
    assert observer.returncode == 0, (tmp_path / "observer.err").read_text()[-2000:]
    after = {h: lan.counters(h) for h in lan.hosts}
    for p in (plant, learner):
        assert procs.stop(p) == 0, log_text(tmp_path, p.label)
    assert procs.stop(logger, signal.SIGTERM) == 0, log_text(tmp_path, "logger")
    return {"rows": [json.loads(line) for line in out.splitlines() if line.strip()],
            "bag": logview.info(tmp_path / "bag"),
            "traffic": {h: {k: after[h][k] - before[h][k] for k in after[h]} for h in lan.hosts}}


def check_learning(result, reference_file):
    """Observer and bag: every trial once, NRMSE equal to the offline run of the same seed, falling."""
    from sim_plants.experiment import run_experiment

    offline = run_experiment("lag", "ptype", TRIALS, seed=0, reference_path=str(reference_file))["trials"]
    rows = result["rows"]
    assert [r["trial"] for r in rows] == list(range(TRIALS))
    for got, ref in zip(rows, offline):
        assert got["nrmse"] == pytest.approx(ref["nrmse"], rel=1e-9, abs=0), (got["trial"], got, ref)
    assert rows[-1]["nrmse"] < rows[0]["nrmse"] / 5
    bag = result["bag"]
    assert bag["complete"]
    counts = {t["topic"]: t["count"] for t in bag["topics"]}
    # Feedforward 0 (published when the learner starts, depth 1) reaches the logger only when its
    # subscription, made on discovering the topic, matches before feedforward 1 replaces it.
    assert counts.pop(f"{NS}/feedforward") in (TRIALS, TRIALS + 1)
    assert counts == {f"{NS}/trial": TRIALS, f"{NS}/learning_status": TRIALS}
    logged = bag["plants"][0]["trials"]
    assert not any(r["stale"] for r in logged)
    assert [r["feedforward_trial"] for r in logged] == list(range(TRIALS))
    for got, ref in zip(logged, offline):
        assert got["nrmse"] == pytest.approx(ref["nrmse"], rel=1e-9, abs=0)


def check_over_udp(result, n_samples):
    """The samples went over the veths: the learner's and the logger's eth0 received at least the Trial
    payload (reference, input, output: 3 x 8 bytes a sample) of every trial, the plant's eth0 sent at
    least twice that (one copy to each subscriber host)."""
    payload = TRIALS * 3 * 8 * n_samples
    traffic = result["traffic"]
    assert traffic["learner"]["rx_bytes"] >= payload, traffic
    assert traffic["logger"]["rx_bytes"] >= payload, traffic
    assert traffic["plant"]["tx_bytes"] >= 2 * payload, traffic


def test_plant_learner_logger_on_three_hosts_learn_as_offline(lan, procs, ros_env, tmp_path, reference_file):
    env = net_env(ros_env, tmp_path)
    result = run_graph(procs, lan, env, tmp_path, reference_file)
    check_learning(result, reference_file)
    check_over_udp(result, np.load(reference_file).size)


@JAZZY_DISCOVERY_SERVER
def test_discovery_server_graph_learns_and_hides_it_from_simple_discovery(lan, procs, ros_env, tmp_path,
                                                                          reference_file):
    server_ip = lan.address("logger")
    env = net_env(ros_env, tmp_path, discovery_server=f"{server_ip}:{DS_PORT}")
    server = procs.start(lan.prefix_command("logger") + [str(ILC), "discovery-server", "--ip", server_ip,
                                                         "--port", str(DS_PORT)],
                         env=env, stdout=open(tmp_path / "server.log", "w"))
    outsiders = []

    def simple_observer():
        # the same domain with simple (multicast) discovery: discovery-server clients never answer it
        plain = {k: v for k, v in env.items() if k != "ROS_DISCOVERY_SERVER"}
        outsiders.append(procs.start(lan.prefix_command("learner") + monitor_argv(1, 8), env=plain,
                                     stderr=open(tmp_path / "outsider.err", "w")))

    # The logger learns each topic's type from the ROS graph before it subscribes; a plain discovery-server
    # client hears only of topics it already has endpoints on (never subscribes: 0 messages, measured),
    # so the logger runs as a super client, which receives the whole graph.
    result = run_graph(procs, lan, env, tmp_path, reference_file, logger_env={"ROS_SUPER_CLIENT": "TRUE"},
                       extra_observer=simple_observer)
    assert server.poll() is None, (tmp_path / "server.log").read_text()
    check_learning(result, reference_file)
    check_over_udp(result, np.load(reference_file).size)
    out, _ = outsiders[0].communicate(timeout=30)
    assert out == "" and outsiders[0].returncode == 2, (out, (tmp_path / "outsider.err").read_text())
    assert "no trial on /lag/learning_status" in (tmp_path / "outsider.err").read_text()


def test_remove_stale_deletes_namespaces_of_dead_runs_only(lan):
    from ros_support.netns import PREFIX, run_ip

    gone = subprocess.Popen(["true"])
    gone.wait()  # reaped: its process id names no process now
    dead = f"{PREFIX}{gone.pid}-x"
    run_ip("netns", "add", dead)
    try:
        removed = remove_stale()
        assert dead in removed
        assert dead not in list_namespaces()
        assert all(lan.namespace(h) in list_namespaces() for h in lan.hosts)  # this (live) run keeps its own
    finally:
        if dead in list_namespaces():
            run_ip("netns", "delete", dead)
