"""Learner latency on one host vs across network namespaces; prints ONE JSON object.

The graph of tests/test_multihost.py (plant, learner, trial logger as separate processes; lag + P-type
by default) run three ways:

- ``one_host``: no namespaces, the project's default environment (LOCALHOST discovery, Fast DDS
  shared memory allowed);
- ``three_hosts``: plant, learner and logger each in its own network namespace on a private bridge
  (tests/ros_support/netns.py), ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, UDPv4 only;
- ``three_hosts_discovery_server``: the same with a Fast DDS discovery server in the logger's namespace
  (ROS_DISCOVERY_SERVER; the logger as super client).

Latency per trial k from the bag (header stamps on the one system clock all namespaces share):
``learner_ms`` = Trial k stamped by the plant -> Feedforward k+1 stamped by the learner (one hop plant ->
learner, validation, the law update, publishing); ``to_logger_ms`` = Trial k stamp -> Feedforward k+1
received by the logger (one more hop, learner -> logger host). The veth byte counters per host are
reported for the namespace runs. Needs root (network namespaces).

Usage: python bench/bench_multihost.py [--plant lag|printhead] [--trials K] [--tiles T]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

from ilc_nodes.graph import free_domain_id, stop_process

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))

LAWS = {"lag": "ptype", "printhead": "ililc"}


def run_graph(plant, trials, ref, env, work, prefix=lambda host: [], logger_env=None) -> None:
    """Start logger, learner, plant (exit_when_done); wait for the plant; stop the others."""
    from ilc_nodes.graph import node_command, ros_args

    ns = f"/{plant}"
    topics = [f"{ns}/trial", f"{ns}/feedforward", f"{ns}/learning_status"]

    def start(host, node, node_ns, params, extra=None):
        log = open(work / f"{host}.log", "w")
        return subprocess.Popen(prefix(host) + node_command(node) + ros_args(node_ns, params),
                                env={**env, **(extra or {})}, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)

    ref_params = {"reference_file": str(ref)} if ref else {}
    logger = start("logger", "trial_logger", "", {"output": str(work / "bag"), "topics": topics}, logger_env)
    learner = start("learner", "learner", ns, {"model": plant, "law": LAWS[plant], **ref_params})
    plant_p = start("plant", "plant", ns, {"plant": plant, "n_trials": trials, "wait_for_subscribers": 2,
                                           "exit_when_done": True, "feedforward_timeout": 30.0, **ref_params})
    try:
        plant_p.wait(120 + 5 * trials)
        wait_for_line(work / "learner.log", f"trial {trials - 1}: NRMSE", 30.0)  # its answer to the last trial
    finally:
        for p in (plant_p, logger, learner):  # the logger drains what the learner published
            stop_process(p, timeout=30)


def wait_for_line(path, text: str, timeout: float) -> None:
    """Wait (at most ``timeout`` s) until the log file ``path`` contains ``text``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and text not in pathlib.Path(path).read_text():
        time.sleep(0.05)


def latencies(bag_dir) -> dict:
    """learner_ms / to_logger_ms percentiles and the distinct trials, statuses and feedforwards in the bag."""
    from ilc_nodes.bag import deserializer, read_bag

    decode = deserializer()
    trial_stamp, ff_stamp, ff_logged, statuses = {}, {}, {}, set()
    for m in read_bag(bag_dir).messages:
        if m.msgtype.endswith("/LearningStatus"):
            statuses.add(int(decode(m.msgtype, m.data).trial))
        elif m.msgtype.endswith("/Trial") or m.msgtype.endswith("/Feedforward"):
            msg = decode(m.msgtype, m.data)
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if m.msgtype.endswith("/Trial"):
                trial_stamp.setdefault(int(msg.trial), t)
            else:
                ff_stamp.setdefault(int(msg.trial), t)
                ff_logged.setdefault(int(msg.trial), m.log_time * 1e-9)
    ks = [k for k in sorted(trial_stamp) if k + 1 in ff_stamp]
    learner = np.array([ff_stamp[k + 1] - trial_stamp[k] for k in ks]) * 1e3
    logger = np.array([ff_logged[k + 1] - trial_stamp[k] for k in ks]) * 1e3
    return {"trials_logged": len(trial_stamp), "statuses_logged": len(statuses), "feedforwards_logged": len(ff_stamp),
            "pairs": len(ks),
            "learner_ms_p50": float(np.percentile(learner, 50)), "learner_ms_p95": float(np.percentile(learner, 95)),
            "to_logger_ms_p50": float(np.percentile(logger, 50)), "to_logger_ms_p95": float(np.percentile(logger, 95))}


def one_host(plant, trials, ref, base_env, work) -> dict:
    env = dict(base_env, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    run_graph(plant, trials, ref, env, work)
    return latencies(work / "bag")


def three_hosts(plant, trials, ref, base_env, work, discovery_server: bool) -> dict:
    from ros_support.netns import Lan, remove_stale, udp_only_env

    from ilc_nodes.cli.discovery import server_command

    remove_stale()
    env = udp_only_env(dict(base_env, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET"), work)
    with Lan(["plant", "learner", "logger"]) as lan:
        server, logger_env = None, None
        if discovery_server:
            address = lan.address("logger")
            argv, extra = server_command(0, address, 11811)
            env["ROS_DISCOVERY_SERVER"] = f"{address}:11811"
            server = subprocess.Popen(lan.prefix_command("logger") + argv, env={**env, **extra},
                                      stdout=open(work / "server.log", "w"), stderr=subprocess.STDOUT,
                                      start_new_session=True)
            logger_env = {"ROS_SUPER_CLIENT": "TRUE"}
        before = {h: lan.counters(h) for h in lan.hosts}
        try:
            run_graph(plant, trials, ref, env, work, prefix=lan.prefix_command, logger_env=logger_env)
        finally:
            if server is not None:
                stop_process(server, timeout=30)
        after = {h: lan.counters(h) for h in lan.hosts}
    out = latencies(work / "bag")
    out["veth_bytes"] = {h: {"rx": after[h]["rx_bytes"] - before[h]["rx_bytes"],
                             "tx": after[h]["tx_bytes"] - before[h]["tx_bytes"]} for h in after}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", choices=sorted(LAWS), default="lag")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--tiles", type=int, default=1, help="repeat the plant's reference this many times (lag only)")
    args = ap.parse_args()
    from sim_plants.registry import get_setup

    base = dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id()), PYTHONUNBUFFERED="1")
    with tempfile.TemporaryDirectory(prefix="bench_multihost_") as tmp:
        tmp = pathlib.Path(tmp)
        base["ROS_LOG_DIR"] = str(tmp / "ros_log")
        ref = None
        r = get_setup(args.plant).reference()
        if args.tiles > 1:
            ref = tmp / "reference.npy"
            r = np.tile(r, args.tiles)
            np.save(ref, r)
        runs = {}
        for name in ("one_host", "three_hosts", "three_hosts_discovery_server"):
            work = tmp / name
            work.mkdir()
            if name == "one_host":
                runs[name] = one_host(args.plant, args.trials, ref, base, work)
            else:
                runs[name] = three_hosts(args.plant, args.trials, ref, base, work, name.endswith("server"))
    print(json.dumps({"plant": args.plant, "law": LAWS[args.plant], "n_samples": int(r.size),
                      "trials": args.trials, "runs": runs, "units": {"*_ms_*": "ms", "veth_bytes": "bytes"}}))


if __name__ == "__main__":
    main()
