"""ROS node-layer benchmark; prints ONE JSON object.

1. Printhead + ILILC through ROS with the trial logger on (separate processes, Fast DDS on
   localhost, private domain): trials/s end to end; the learner latency from the plant
   publishing Trial k to the learner publishing Feedforward k+1 (header stamps, one system
   clock: one DDS hop, deserialisation, validation, the law update, publishing); plant_ms,
   Feedforward k+1 published -> Trial k+1 published (one hop and the simulated trial); and the
   truth simulation's time per trial measured in this process just before (truth_trial_ms).
2. Trial logger throughput: pre-serialised 100 000-sample Trial messages (2.4 MB each) published
   as fast as the reliable QoS lets them through (at most 8 unacknowledged), MB/s of Trial data
   from the first publish until the bag is finalised, and drops (bag count vs published).

Usage: python bench/bench_ros.py [--trials K] [--big-trials M] [--compression zstd|lz4]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np


def start(node, ns, params, env, log):
    from ilc_nodes.graph import node_command, ros_args

    return subprocess.Popen(node_command(node) + ros_args(ns, params), env=env, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def stop(p, sig=signal.SIGINT, timeout=30):
    if p.poll() is None:
        os.killpg(p.pid, sig)
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return p.returncode


def bench_graph(plant, law, trials, env, work, monitor):
    from ilc_topics.qos import FEEDFORWARD_SUB_QOS, STATUS_QOS, TRIAL_QOS

    from ilc_msgs.msg import Feedforward, LearningStatus, Trial

    sim_ms = truth_trial_ms(plant)  # just before the graph: the machine's load varies
    ns = f"/{plant}"
    t_trial, t_ff = {}, {}  # header stamps [s]: when the plant / the learner published (one system clock)
    monitor.subscribe(f"{ns}/trial", Trial, TRIAL_QOS, callback=lambda t, m: t_trial.setdefault(int(m.trial), stamp(m)))
    monitor.subscribe(f"{ns}/feedforward", Feedforward, FEEDFORWARD_SUB_QOS,
                      callback=lambda t, m: t_ff.setdefault(int(m.trial), stamp(m)))
    status = monitor.subscribe(f"{ns}/learning_status", LearningStatus, STATUS_QOS)
    logger = start("trial_logger", "", {"output": str(work / "graph_bag")}, env, work / "graph_logger.log")
    learner = start("learner", ns, {"model": plant, "law": law}, env, work / "graph_learner.log")
    monitor.wait_for(lambda: status.get_publisher_count() > 0, 120, "learner")
    plant_p = start("plant", ns, {"plant": plant, "n_trials": trials, "wait_for_subscribers": 3,
                                  "feedforward_timeout": 10.0}, env, work / "graph_plant.log")
    monitor.wait_for(lambda: len(monitor.messages(f"{ns}/learning_status")) >= trials, 60 + trials, "all trials")
    for p in (plant_p, learner, logger):
        stop(p)
    from ilc_nodes import logview

    info = logview.info(work / "graph_bag")
    rows = info["plants"][0]["trials"]
    stale = sum(r["stale"] for r in rows)
    ks = sorted(t_trial)
    span = t_trial[ks[-1]] - t_trial[ks[0]]
    lat = np.array([t_ff[k + 1] - t_trial[k] for k in ks if k + 1 in t_ff]) * 1e3
    plant_ms = np.array([t_trial[k + 1] - t_ff[k + 1] for k in ks if k + 1 in t_ff and k + 1 in t_trial]) * 1e3
    upd = np.array([s.update_seconds for s in monitor.messages(f"{ns}/learning_status")]) * 1e3
    return {"plant": plant, "law": law, "n_samples": rows[0]["n"], "trials": trials,
            "trials_per_second": (len(ks) - 1) / span if span > 0 else None, "truth_trial_ms": sim_ms,
            "latency_ms_p50": float(np.percentile(lat, 50)), "latency_ms_p95": float(np.percentile(lat, 95)),
            "latency_ms_max": float(lat.max()), "law_update_ms_p95": float(np.percentile(upd, 95)),
            "plant_ms_p50": float(np.percentile(plant_ms, 50)),
            "logged_trials": len(rows), "stale_trials": int(stale)}


def stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def truth_trial_ms(plant, repeats=5):
    """Median wall time of one truth-simulation trial in this process (what the plant node spends
    per trial before any ROS work): the floor of the end-to-end trial period."""
    from sim_plants.registry import get_setup

    setup = get_setup(plant)
    r = setup.reference()
    truth = setup.truth(r, seed=0)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        truth.run_trial(np.zeros(r.size))
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def bench_logger(n_samples, count, compression, env, work, monitor):
    from ilc_topics.qos import TRIAL_QOS
    from ilc_topics.validation import to_array
    from rclpy.serialization import serialize_message

    from ilc_msgs.msg import Trial

    rng = np.random.default_rng(0)
    k = np.arange(n_samples)
    base = Trial()
    base.plant, base.sample_time = "bench", 1e-5
    base.reference = to_array(np.sin(2 * np.pi * k / n_samples))
    base.input = to_array(np.cos(2 * np.pi * k / n_samples))
    payloads = []
    for j in range(count):  # fresh measurement noise in every trial, as a real plant's output has
        base.trial = j
        base.output = to_array(np.sin(2 * np.pi * k / n_samples) + 1e-4 * rng.standard_normal(n_samples))
        payloads.append(serialize_message(base))
    size = len(payloads[0])
    logger = start("trial_logger", "", {"output": str(work / "big_bag"), "compression": compression,
                                        "topics": ["/bench/trial"]}, env, work / "big_logger.log")
    pub = monitor.publisher("/bench/trial", Trial, TRIAL_QOS)
    monitor.wait_for(lambda: pub.get_subscription_count() > 0, 60, "logger subscription")
    time.sleep(0.5)
    t0 = time.perf_counter()
    for j, data in enumerate(payloads):
        pub.publish(data)
        if j % 4 == 3:
            pub.wait_for_all_acked()  # reliable: never more than a few unacknowledged trials in flight
    pub.wait_for_all_acked()
    t_acked = time.perf_counter()
    stop(logger)
    t_done = time.perf_counter()
    from ilc_nodes.bag import read_bag

    res = read_bag(work / "big_bag")
    logged = [m for m in res.messages if m.topic == "/bench/trial"]
    log_text = (work / "big_logger.log").read_text()
    mb = count * size / 1e6
    return {"n_samples": n_samples, "message_bytes": size, "published": count, "logged": len(logged),
            "dropped": count - len(logged), "bag_complete": res.complete, "compression": compression,
            "mb_per_second": mb / (t_done - t0), "mb_per_second_delivery": mb / (t_acked - t0),
            "bag_mb": sum(f.stat().st_size for f in (work / "big_bag").glob("*.mcap")) / 1e6,
            "back_pressure_waits": int(log_text.split("back-pressure waits ")[1].split(",")[0])
            if "back-pressure waits " in log_text else None}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--big-trials", type=int, default=60)
    ap.add_argument("--big-samples", type=int, default=100_000)
    ap.add_argument("--compression", default="zstd")
    args = ap.parse_args()
    from ilc_nodes.monitor import Monitor
    from sim_plants.registry import PLANTS

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = random.randint(101, 200)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    plant = "printhead" if "printhead" in PLANTS else "lag"
    law = "ililc" if plant == "printhead" else "ptype"
    with tempfile.TemporaryDirectory(prefix="bench_ros_") as tmp:
        work = pathlib.Path(tmp)
        os.environ["ROS_LOG_DIR"] = str(work / "ros_log")
        env["ROS_LOG_DIR"] = str(work / "ros_log")
        monitor = Monitor(domain, "bench_monitor")
        try:
            graph = bench_graph(plant, law, args.trials, env, work, monitor)
            logger = bench_logger(args.big_samples, args.big_trials, args.compression, env, work, monitor)
        finally:
            monitor.close()
    out = {"bench": "ros", "cpu_count": os.cpu_count(), "graph": graph, "logger": logger,
           "targets": {"trials_per_second": 20, "latency_ms_p95": 50, "logger_mb_per_second": 50},
           "meets": {"trials_per_second": (graph["trials_per_second"] or 0) >= 20,
                     "latency_ms_p95": graph["latency_ms_p95"] <= 50,
                     "logger_mb_per_second": logger["mb_per_second"] >= 50 and logger["dropped"] == 0}}
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
