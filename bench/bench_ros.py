"""ROS loop benchmark (issue 15): printhead + ILILC through ROS, with and without the logger; prints ONE JSON object.

1. The graph (separate processes, Fast DDS on localhost, private domain), watched by no process of the
   bench's while it runs: trials/s end to end (from the plant's Trial stamps in the logger's bag; without
   the logger, from the rcutils stamps of the learner's per-trial log lines); from the bag, the learner
   latency from the plant publishing Trial k to the learner publishing Feedforward k+1 (header stamps, one
   system clock: one DDS hop, deserialisation, validation, the law update, publishing) and plant_ms,
   Feedforward k+1 published -> Trial k+1 published (one hop and the simulated trial). Once with the trial
   logger recording, once without.
2. The floor (bench/ros_floor.py): the same simulation and update alone through bare rclpy nodes, in two
   processes and in one, each with the logger and without, and in one process with the logger's node
   inside it too; no rclpy layout of the nodes' work is faster.
3. The offline loop of the same plant and law in this process (`ilc experiment`'s loop, setup excluded),
   before the graphs and after the floors: the ratios are against the mean of the two (the machine's
   speed drifts); the target is ros_over_offline >= 0.6.
4. A breakdown of one trial's work measured in this process: truth simulation, law update,
   Trial (de)serialisation of the N-sample message, the learner's validation, the error metrics.
5. dds_round_trip: the middleware's floor, two bare rclpy processes (SingleThreadedExecutor, Trial
   QoS) echoing an N-sample Trial: round-trip ms (two hops, no work), p50 and p95 of 500.

Progress goes to stderr, the JSON to stdout. The trial logger's own throughput is bench/bench_logger.py's.

Usage: python bench/bench_ros.py [--trials K]   (--echo / --ping: the round trip's two processes)
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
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


def bench_graph(plant, law, trials, env, work, with_logger=True):
    """One run of the graph, observed by no process of the bench's (an observer would be one more process on
    the 2 cores and one more reader the learner publishes to): the plant exits after ``trials`` trials. The
    rate comes from the plant's Trial stamps in the logger's bag (with_logger) or from the learner's per-trial
    log lines (their rcutils time stamps); the latencies from the bag."""
    sim_ms = truth_trial_ms(plant)  # just before the graph: the machine's load varies
    ns = f"/{plant}"
    logger = start("trial_logger", "", {"output": str(work / "graph_bag")}, env, work / "graph_logger.log") \
        if with_logger else None
    nodes = [logger] if logger else []
    try:
        nodes.append(start("learner", ns, {"model": plant, "law": law}, env, work / "graph_learner.log"))
        nodes.append(start("plant", ns, {"plant": plant, "n_trials": trials, "exit_when_done": True,
                                         "wait_for_subscribers": 2 if with_logger else 1, "feedforward_timeout": 10.0},
                           env, work / "graph_plant.log"))
        if nodes[-1].wait(timeout=120 + trials) != 0:
            raise RuntimeError(f"the plant failed: {(work / 'graph_plant.log').read_text()[-2000:]}")
    finally:  # a failed run leaves no node behind: plant, learner, then the logger
        for p in reversed(nodes):
            stop_process(p, timeout=30)
    out = {"plant": plant, "law": law, "trials": trials, "truth_trial_ms": sim_ms,
           "stale_trials": (work / "graph_plant.log").read_text().count("(stale)")}
    if with_logger:
        out.update(bag_timing(work / "graph_bag", ns))
    else:
        out["trials_per_second"] = rate(learner_log_stamps(work / "graph_learner.log"))
    return out


LOG_FORMAT = "[{severity}] [{time}] [{name}]: {message}"  # rcutils' default console format, set for the nodes
TRIAL_LINE = re.compile(r"^\[INFO\] \[(\d+\.\d+)\] \[[^\]]*learner\]: trial \d+: NRMSE")


def learner_log_stamps(log) -> list[float]:
    """The rcutils time stamps [s] of the learner's per-trial log lines, one per trial."""
    return [float(m.group(1)) for m in map(TRIAL_LINE.match, log.read_text().splitlines()) if m]


def rate(stamps) -> float:
    """Trials/s from one time stamp [s] per trial: first to last."""
    stamps = sorted(stamps)
    return (len(stamps) - 1) / (stamps[-1] - stamps[0])


def bag_timing(bag, ns) -> dict:
    """From the logger's bag: the rate (Trial stamps), the learner latency (Trial k published -> Feedforward k+1
    published), plant_ms (Feedforward k+1 published -> Trial k+1 published), by header stamps (one system
    clock), and the learner's update times (LearningStatus)."""
    from ilc_nodes.bag import deserializer, read_bag

    decode, t_trial, t_ff, upd = deserializer(), {}, {}, []
    for m in read_bag(bag).messages:
        if m.topic in (f"{ns}/trial", f"{ns}/feedforward"):
            msg = decode(m.msgtype, m.data)
            (t_trial if m.topic.endswith("/trial") else t_ff).setdefault(int(msg.trial), stamp(msg))
        elif m.topic == f"{ns}/learning_status":
            upd.append(1e3 * decode(m.msgtype, m.data).update_seconds)
    ks = sorted(t_trial)
    lat = np.array([t_ff[k + 1] - t_trial[k] for k in ks if k + 1 in t_ff]) * 1e3
    plant_ms = np.array([t_trial[k + 1] - t_ff[k + 1] for k in ks if k + 1 in t_ff and k + 1 in t_trial]) * 1e3
    return {"logged_trials": len(ks), "trials_per_second": rate(t_trial.values()),
            "law_update_ms_p95": float(np.percentile(upd, 95)),
            "latency_ms_p50": float(np.percentile(lat, 50)), "latency_ms_p95": float(np.percentile(lat, 95)),
            "latency_ms_max": float(lat.max()), "plant_ms_p50": float(np.percentile(plant_ms, 50))}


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
    """Trials/s of the offline loop (sim_plants.trial_loop.run_trials, `ilc experiment`'s loop) in this
    process, its setup (law, truth) excluded as the graph's start-up is."""
    from sim_plants.registry import get_setup
    from sim_plants.trial_loop import run_trials

    setup = get_setup(plant)
    r = setup.reference()
    learner, truth = setup.make_law(law, r), setup.truth(r, seed=0)
    t0 = time.perf_counter()
    run_trials(truth, learner, r, trials)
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


def floor_loop(trials, layout, with_logger, env, work) -> float:
    """Trials/s of bench/ros_floor.py's floor loop: ``layout`` "two" (processes), "one" (process) or "all" (the
    logger in that process too: with_logger only)."""
    floor = [sys.executable, str(pathlib.Path(__file__).with_name("ros_floor.py"))]
    readers = 2 if with_logger else 1
    helpers = [start("trial_logger", "", {"output": str(work / f"floor_{layout}_bag")}, env,
                     work / f"floor_{layout}_logger.log")] if with_logger and layout != "all" else []
    try:
        if layout == "two":
            helpers.append(subprocess.Popen(floor + ["learner"], env=env, start_new_session=True))
        args = {"two": ["plant"], "one": ["both"], "all": ["all"]}[layout] + [str(trials), str(readers)]
        if layout == "all":
            args.append(str(work / "floor_all_bag"))
        out = subprocess.run(floor + args, env=env, capture_output=True, text=True, timeout=120 + trials, check=True)
    finally:
        for p in reversed(helpers):
            stop_process(p, timeout=30)
    return json.loads(out.stdout.strip().splitlines()[-1])["trials_per_second"]


def progress(text: str) -> None:
    print(f"bench_ros: {text}", file=sys.stderr, flush=True)


def fresh_env(work) -> dict:
    """A private domain, the nodes' logs under ``work``, rcutils' default console format."""
    return dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id()), PYTHONUNBUFFERED="1", ROS_LOG_DIR=str(work / "log"),
                RCUTILS_CONSOLE_OUTPUT_FORMAT=LOG_FORMAT)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--echo", type=int, metavar="N", help=argparse.SUPPRESS)
    ap.add_argument("--ping", type=int, metavar="N", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.echo or args.ping:
        round_trip_node("echo" if args.echo else "ping", args.echo or args.ping)
        return
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    plant, law, loggers = "printhead", "ililc", (("with_logger", True), ("without_logger", False))
    progress(f"offline loop, {args.trials} trials")
    offline = [offline_rate(plant, law, args.trials)]
    runs, floor = {}, {"two_processes": {}, "one_process": {}, "one_process_logger_inside": {}}
    with tempfile.TemporaryDirectory(prefix="bench_ros_") as tmp:
        work = pathlib.Path(tmp)
        for label, with_logger in loggers:
            progress(f"graph {label}, {args.trials} trials")
            (work / label).mkdir()
            runs[label] = bench_graph(plant, law, args.trials, fresh_env(work / label), work / label, with_logger)
        for layout, key in (("two", "two_processes"), ("one", "one_process"), ("all", "one_process_logger_inside")):
            for label, with_logger in loggers[:1] if layout == "all" else loggers:
                progress(f"floor, {key}, {label}, {args.trials} trials")
                (work / f"{key}_{label}").mkdir()
                floor[key][label] = floor_loop(args.trials, layout, with_logger, fresh_env(work / f"{key}_{label}"),
                                               work / f"{key}_{label}")
    progress("offline loop again, then the breakdown and the DDS round trip")
    offline.append(offline_rate(plant, law, args.trials))
    breakdown_figures = breakdown(plant, law)
    n = breakdown_figures["n_samples"]
    round_trip = dds_round_trip(n, dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id())))
    base = float(np.mean(offline))  # the machine's speed drifts: the mean of a run before and one after
    ros = runs["with_logger"]["trials_per_second"]
    out = {"bench": "ros", "cpu_count": os.cpu_count(), "load_average": os.getloadavg(), "graph": runs,
           "floor_trials_per_second": floor,
           "offline_trials_per_second": offline, "ros_over_offline": ros / base,
           "without_logger_over_offline": runs["without_logger"]["trials_per_second"] / base,
           "floor_over_offline": {k: {label: v / base for label, v in f.items()} for k, f in floor.items()},
           "breakdown": breakdown_figures, "dds_round_trip_ms": round_trip,
           "targets": {"trials_per_second": 100, "ros_over_offline": 0.6},
           "meets": {"trials_per_second": ros >= 100, "ros_over_offline": ros / base >= 0.6}}
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
