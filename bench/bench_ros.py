"""ROS loop benchmark (issue 15): printhead + ILILC through ROS, with and without the logger; prints ONE JSON object.

1. The graph (separate processes, Fast DDS on localhost, private domain): trials/s end to end; the
   learner latency from the plant publishing Trial k to the learner publishing Feedforward k+1
   (header stamps, one system clock: one DDS hop, deserialisation, validation, the law update,
   publishing); plant_ms, Feedforward k+1 published -> Trial k+1 published (one hop and the
   simulated trial). Once with the trial logger recording, once without.
2. The offline loop of the same plant and law in this process (`ilc experiment`'s loop):
   trials/s, the baseline the ROS loop is compared with (target >= 0.6 x).
3. A breakdown of one trial's work measured in this process: truth simulation, law update,
   Trial (de)serialisation of the N-sample message, the learner's validation, the error metrics;
   the rest of the trial period is the two DDS hops and the nodes' Python overhead.
4. dds_round_trip: the middleware's floor, two bare rclpy processes (SingleThreadedExecutor, Trial
   QoS) echoing an N-sample Trial: round-trip ms (two hops, no work), p50 and p95 of 500.

The trial logger's own throughput is bench/bench_logger.py's.

Usage: python bench/bench_ros.py [--trials K]   (--echo / --ping: the round trip's two processes)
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


def start(node, ns, params, env, log):
    from ilc_nodes.graph import node_command, ros_args

    return subprocess.Popen(node_command(node) + ros_args(ns, params), env=env, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def bench_graph(plant, law, trials, env, work, monitor, with_logger=True):
    """One run of the graph. The bench observes only LearningStatus (150 B per trial): a reader of the
    48 kB Trial here would be one more subscriber the plant waits for and one more process on the 2
    cores. The stamps of Trial and Feedforward come from the logger's bag afterwards (with_logger)."""
    from ilc_msgs.msg import LearningStatus
    from ilc_nodes.answers import STATUS
    from ilc_nodes.trial_logger_node import subscription_qos

    every_status = subscription_qos(STATUS)  # keep-all, as the logger reads: a lagging bench loses none

    sim_ms = truth_trial_ms(plant)  # just before the graph: the machine's load varies
    ns = f"/{plant}"
    status = monitor.subscribe(f"{ns}/learning_status", LearningStatus, every_status)
    logger = start("trial_logger", "", {"output": str(work / "graph_bag")}, env, work / "graph_logger.log") \
        if with_logger else None
    nodes = [logger] if logger else []
    try:
        nodes.append(start("learner", ns, {"model": plant, "law": law}, env, work / "graph_learner.log"))
        monitor.wait_for(lambda: status.get_publisher_count() > 0, 120, "learner")
        nodes.append(start("plant", ns, {"plant": plant, "n_trials": trials,
                                         "wait_for_subscribers": 2 if with_logger else 1, "feedforward_timeout": 10.0},
                           env, work / "graph_plant.log"))
        monitor.wait_for(lambda: len(monitor.messages(f"{ns}/learning_status")) >= trials, 60 + trials, "all trials")
    finally:  # a failed run leaves no node behind: plant, learner, then the logger
        for p in reversed(nodes):
            stop_process(p, timeout=30)
    statuses = monitor.messages(f"{ns}/learning_status")
    t_status = sorted(stamp(m) for m in statuses)  # the learner's stamps [s], one per trial
    span = t_status[-1] - t_status[0]
    upd = np.array([s.update_seconds for s in statuses]) * 1e3
    out = {"plant": plant, "law": law, "trials": trials,
           "trials_per_second": (len(t_status) - 1) / span if span > 0 else None, "truth_trial_ms": sim_ms,
           "law_update_ms_p95": float(np.percentile(upd, 95)),
           "stale_trials": (work / "graph_plant.log").read_text().count("(stale)")}
    if with_logger:
        out.update(bag_timing(work / "graph_bag", ns))
    return out


def bag_timing(bag, ns) -> dict:
    """From the logger's bag: the learner latency (Trial k published -> Feedforward k+1 published) and
    plant_ms (Feedforward k+1 published -> Trial k+1 published), by header stamps (one system clock)."""
    from ilc_nodes.bag import deserializer, read_bag

    decode, t_trial, t_ff = deserializer(), {}, {}
    for m in read_bag(bag).messages:
        if m.topic in (f"{ns}/trial", f"{ns}/feedforward"):
            msg = decode(m.msgtype, m.data)
            (t_trial if m.topic.endswith("/trial") else t_ff).setdefault(int(msg.trial), stamp(msg))
    ks = sorted(t_trial)
    lat = np.array([t_ff[k + 1] - t_trial[k] for k in ks if k + 1 in t_ff]) * 1e3
    plant_ms = np.array([t_trial[k + 1] - t_ff[k + 1] for k in ks if k + 1 in t_ff and k + 1 in t_trial]) * 1e3
    return {"logged_trials": len(ks), "latency_ms_p50": float(np.percentile(lat, 50)),
            "latency_ms_p95": float(np.percentile(lat, 95)), "latency_ms_max": float(lat.max()),
            "plant_ms_p50": float(np.percentile(plant_ms, 50))}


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


def offline_rate(plant, law, trials):
    """Trials/s of the offline loop (sim_plants.experiment.run_experiment) in this process."""
    from sim_plants.experiment import run_experiment

    t0 = time.perf_counter()
    run_experiment(plant, law, trials)
    return trials / (time.perf_counter() - t0)


def median_ms(fn, repeats=30) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def breakdown(plant, law) -> dict:
    """Median cost [ms] of each piece of one trial's work, measured in this process."""
    from ilc_topics.validation import from_field, to_array, trial_problem
    from rclpy.serialization import deserialize_message, serialize_message

    from ilc_core.metrics import trial_metrics
    from ilc_msgs.msg import Trial
    from sim_plants.registry import get_setup

    setup = get_setup(plant)
    r = setup.reference()
    learner = setup.make_law(law, r)
    truth = setup.truth(r, seed=0)
    result = truth.run_trial(learner.initial_input())
    msg = Trial()
    msg.plant, msg.trial, msg.sample_time = plant, 0, float(setup.sample_time)
    msg.reference, msg.input, msg.output = to_array(r), to_array(result.input), to_array(result.output)
    data = serialize_message(msg)
    back = deserialize_message(data, Trial)
    return {"n_samples": int(r.size), "message_bytes": len(data),
            "truth_trial_ms": median_ms(lambda: truth.run_trial(result.input), 10),
            "law_update_ms": median_ms(lambda: learner.update(result.input, result.output), 10),
            "serialise_ms": median_ms(lambda: serialize_message(msg)),
            "deserialise_ms": median_ms(lambda: deserialize_message(data, Trial)),
            "fields_to_numpy_ms": median_ms(lambda: [from_field(back.reference), from_field(back.input),
                                                     from_field(back.output)]),
            "validation_ms": median_ms(lambda: trial_problem(plant, r, msg.sample_time, plant, msg.sample_time,
                                                             r, result.input, result.output)),
            "metrics_ms": median_ms(lambda: trial_metrics(r, result.output))}


def round_trip_node(role: str, n: int) -> None:
    """One side of dds_round_trip: 'echo' republishes every Trial on ping as pong; 'ping' sends 500 and
    prints the round-trip figures [ms] as JSON (the first 50 are warm-up)."""
    import rclpy
    from ilc_topics.qos import TRIAL_QOS
    from ilc_topics.validation import to_array
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from ilc_msgs.msg import Trial

    rclpy.init()
    node = rclpy.create_node(f"round_trip_{role}")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if role == "echo":
        pong = node.create_publisher(Trial, "pong", TRIAL_QOS)
        node.create_subscription(Trial, "ping", pong.publish, TRIAL_QOS)
        try:
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            return
    msg = Trial()
    msg.plant, msg.reference = "round_trip", to_array(np.zeros(n))
    msg.input, msg.output = msg.reference, msg.reference
    ping, back = node.create_publisher(Trial, "ping", TRIAL_QOS), []
    node.create_subscription(Trial, "pong", lambda m: back.append(time.perf_counter()), TRIAL_QOS)
    while ping.get_subscription_count() < 1 or node.count_publishers("pong") < 1:
        executor.spin_once(timeout_sec=0.1)
    time.sleep(0.5)  # both sides matched both ways
    rtt = []
    for k in range(500):
        msg.trial, count, t0 = k, len(back), time.perf_counter()
        ping.publish(msg)
        while len(back) == count:
            executor.spin_once(timeout_sec=1.0)
        rtt.append(1e3 * (back[-1] - t0))
    rtt = np.array(rtt[50:])
    print(json.dumps({"n_samples": n, "p50_ms": float(np.median(rtt)), "p95_ms": float(np.percentile(rtt, 95))}))


def dds_round_trip(n: int, env) -> dict:
    echo = subprocess.Popen([sys.executable, __file__, "--echo", str(n)], env=env, start_new_session=True)
    try:
        out = subprocess.run([sys.executable, __file__, "--ping", str(n)], env=env, capture_output=True, text=True,
                             timeout=120, check=True)
    finally:
        stop_process(echo)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--echo", type=int, metavar="N", help=argparse.SUPPRESS)
    ap.add_argument("--ping", type=int, metavar="N", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.echo or args.ping:
        round_trip_node("echo" if args.echo else "ping", args.echo or args.ping)
        return
    from ilc_nodes.monitor import Monitor

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    plant, law = "printhead", "ililc"
    runs = {}
    for label, with_logger in (("with_logger", True), ("without_logger", False)):
        domain = free_domain_id()
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
        with tempfile.TemporaryDirectory(prefix="bench_ros_") as tmp:
            work = pathlib.Path(tmp)
            os.environ["ROS_LOG_DIR"] = env["ROS_LOG_DIR"] = str(work / "ros_log")
            monitor = Monitor(domain, "bench_monitor")
            try:
                runs[label] = bench_graph(plant, law, args.trials, env, work, monitor, with_logger)
            finally:
                monitor.close()
    offline = offline_rate(plant, law, args.trials)
    breakdown_figures = breakdown(plant, law)
    n = breakdown_figures["n_samples"]
    round_trip = dds_round_trip(n, dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id())))
    ros = runs["with_logger"]["trials_per_second"] or 0.0
    out = {"bench": "ros", "cpu_count": os.cpu_count(), "load_average": os.getloadavg(), "graph": runs,
           "offline_trials_per_second": offline, "ros_over_offline": ros / offline, "breakdown": breakdown_figures,
           "dds_round_trip_ms": round_trip,
           "targets": {"trials_per_second": 100, "ros_over_offline": 0.6},
           "meets": {"trials_per_second": ros >= 100, "ros_over_offline": ros / offline >= 0.6}}
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
