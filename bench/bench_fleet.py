"""Many channels (`ilc demo --fleet K`) on this machine; prints ONE JSON object.

For each fleet size K: K lag channels with an N-sample reference (default N = 1000) in
/fleet/c000 .., their learners in P learner host processes and their plants in P plant host
processes (ilc_nodes.fleet, as `ilc demo --fleet` starts them), one trial logger; every plant
runs T trials as fast as its feedforward arrives. Measured from the bag and /proc:
- aggregate trials/s: all channels' trials / (last - first Trial header stamp);
- learner latency: Feedforward k+1 stamp - Trial k stamp (one system clock: one DDS hop,
  deserialisation, checks, the law update, the state file with fsync, publishing), p50/p95/max;
- stale trials (Trial.stale) and logger drops (trials published - trials in the bag, and the
  logger's own lost / not-written counts);
- RSS of every process summed, per channel [MB]; in the steady part (20-90 % of the trials, from the
  learners' log lines and /proc): trials/s, CPU ms per trial, the share of a core each process used;
- with --profile: the top functions (own time) of learner host 0 and plant host 0 under cProfile.

Usage: python bench/bench_fleet.py [--counts 8,32,64] [--trials T] [--samples N] [--processes P]
       [--executor events|single|multi] [--variants] [--profile] [--state-save-every N]
--variants also runs the largest K with P = 1 and 4, with the other executors, without state files and
with a state file written after every trial (the one-learner default; the fleet writes every 5th).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import pstats
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

from ilc_nodes.graph import free_domain_id, stop_process

CLK = os.sysconf("SC_CLK_TCK")
STALL = 15.0  # [s] a run without a processed trial for this long is given up (finished: false)


def start(argv, env, log):
    return subprocess.Popen(argv, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)


def proc_figures(pid: int) -> tuple[float, float]:
    """(RSS [MB], CPU seconds user + system) of a live process."""
    status = pathlib.Path(f"/proc/{pid}/status").read_text()
    rss_kb = int(re.search(r"VmRSS:\s+(\d+)", status).group(1))
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return rss_kb / 1024, (int(fields[11]) + int(fields[12])) / CLK


def logger_command(parameters: dict) -> list[str]:
    from ilc_nodes.graph import node_command, ros_args

    return node_command("trial_logger") + ros_args("", parameters)


def host_command(host, params: str, profile: pathlib.Path | None, log_trials: bool) -> list[str]:
    from ilc_nodes.graph import node_command

    args = host.arguments(params)
    if log_trials and host.executable == "learners":
        args.insert(args.index("--ros-args"), "--log-trials")
    if profile is None:
        return node_command(host.executable) + args
    func = {"learners": "host_learners", "plants": "host_plants"}[host.executable]
    code = (f"import cProfile, sys; from ilc_nodes.fleet import {func}; "
            f"cProfile.run('{func}()', {str(profile)!r})")
    return [sys.executable, "-c", code, *args]


def top_functions(path: pathlib.Path, n: int = 8) -> list[dict]:
    stats = pstats.Stats(str(path))
    total = sum(v[2] for v in stats.stats.values())
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:n]
    return [{"function": f"{pathlib.Path(f).name}:{line}({name})", "own_seconds": round(v[2], 3),
             "share": round(v[2] / total, 3)} for (f, line, name), v in rows]


def wait_done(work: pathlib.Path, count: int, trials: int, procs: dict, timeout: float, processed) -> tuple[bool, list]:
    """Poll until every plant logged '<trials> trials done'; (finished, samples of (time [s], trials
    processed (``processed()``: LearningStatus messages received), CPU seconds of every process)).
    False on timeout, a dead process or a stall."""
    deadline = time.monotonic() + timeout
    marker = f"{trials} trials done"
    samples = []
    while time.monotonic() < deadline:
        if any(p.poll() is not None for p in procs.values()):
            return False, samples
        samples.append((time.monotonic(), processed(), {k: proc_figures(p.pid)[1] for k, p in procs.items()}))
        stuck = [s for s in samples if s[0] > samples[-1][0] - STALL]
        if samples[-1][1] and samples[-1][0] - samples[0][0] > STALL and stuck[0][1] == samples[-1][1]:
            return False, samples  # no trial processed for STALL s: a stalled host
        if sum(f.read_text(errors="replace").count(marker) for f in work.glob("plants_*.log")) >= count:
            return True, samples
        time.sleep(0.2)
    return False, samples


def steady(samples: list, total: int) -> dict:
    """Rate and CPU per trial between 20 % and 90 % of the trials (start-up and the tail left out)."""
    inside = [s for s in samples if 0.2 * total <= s[1] <= 0.9 * total]
    if len(inside) < 2 or inside[-1][1] == inside[0][1]:
        return {}
    (t0, n0, c0), (t1, n1, c1) = inside[0], inside[-1]
    cpu = {k: c1[k] - c0[k] for k in c1}
    return {"steady_trials_per_second": (n1 - n0) / (t1 - t0),
            "steady_cpu_ms_per_trial": 1e3 * sum(cpu.values()) / (n1 - n0),
            "steady_cpu_share_per_process": {k: round(v / (t1 - t0), 3) for k, v in cpu.items()}}


def bag_figures(bag: pathlib.Path) -> dict:
    from ilc_nodes.bag import deserializer, read_bag

    res = read_bag(bag)
    decode = deserializer()
    trial, ff, updates = {}, {}, []
    for m in res.messages:
        ns = m.topic.rsplit("/", 1)[0]
        if m.msgtype == "ilc_msgs/msg/Trial":
            msg = decode(m.msgtype, m.data)
            trial.setdefault(ns, {}).setdefault(int(msg.trial), (stamp(msg), bool(msg.stale)))
        elif m.msgtype == "ilc_msgs/msg/Feedforward":
            msg = decode(m.msgtype, m.data)
            ff.setdefault(ns, {}).setdefault(int(msg.trial), stamp(msg))
        elif m.msgtype == "ilc_msgs/msg/LearningStatus":
            updates.append(decode(m.msgtype, m.data).update_seconds)
    if not trial:
        return {"complete": res.complete, "truncated_reason": res.error, "channels_logged": 0, "trials_logged": 0}
    lat = [ff[ns][k + 1] - t for ns, ks in trial.items() for k, (t, _) in ks.items() if k + 1 in ff.get(ns, {})]
    stamps = [t for ks in trial.values() for t, _ in ks.values()]
    n_trials = sum(len(ks) for ks in trial.values())
    lat_ms = 1e3 * np.array(lat)
    return {"complete": res.complete, "channels_logged": len(trial), "trials_logged": n_trials,
            "stale_trials": sum(s for ks in trial.values() for _, s in ks.values()),
            "trials_per_second": (n_trials - len(trial)) / (max(stamps) - min(stamps)),
            "latency_ms_p50": float(np.percentile(lat_ms, 50)), "latency_ms_p95": float(np.percentile(lat_ms, 95)),
            "latency_ms_max": float(lat_ms.max()), "law_update_ms_p95": float(1e3 * np.percentile(updates, 95))}


def stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def logger_counts(log: pathlib.Path) -> dict:
    text = log.read_text(errors="replace")
    found = re.search(r"lost (\d+), not written (\d+)", text)
    return {"logger_lost": int(found.group(1)), "logger_not_written": int(found.group(2))} if found else \
        {"logger_lost": None, "logger_not_written": None}


def run_fleet(count, trials, reference, processes, executor, env, work: pathlib.Path, profile: bool,
              state_files: bool = True, log_trials: bool = False, save_every: int | None = None) -> dict:
    from ilc_topics.qos import STATUS_QOS

    from ilc_msgs.msg import LearningStatus
    from ilc_nodes.graph_spec import fleet_graph, params_document
    from ilc_nodes.monitor import Monitor

    work.mkdir(parents=True)
    nodes, hosts = fleet_graph(count, "ptype", trials, str(work), reference_file=str(reference),
                               processes=processes, executor=executor,
                               **({} if save_every is None else {"state_save_every": save_every}))
    if not state_files:  # what the state file (np.savez, fsync, rename every state_save_every updates) costs
        for n in nodes:
            if n.role == "learner":
                n.parameters["state_file"] = ""
    params = work / "fleet.yaml"
    params.write_text(yaml.safe_dump(params_document(nodes)))
    logger = start(logger_command(nodes[0].parameters), env, work / "logger.log")
    monitor = Monitor(int(env["ROS_DOMAIN_ID"]), "bench_fleet")
    topics = [f"{n.namespace}/learning_status" for n in nodes if n.role == "learner"]
    for t in topics:  # progress: the learners' LearningStatus (small messages)
        monitor.subscribe(t, LearningStatus, STATUS_QOS)
    profiles = {}
    procs = {}
    try:
        for h in hosts:  # learner hosts first; a plant waits for its learner and the logger (wait_for_subscribers 2)
            prof = work / f"{h.executable}.prof" if profile and h.label.endswith(" 0") else None
            if prof:
                profiles[h.executable] = prof
            log = work / f"{h.label.replace(' ', '_')}.log"
            procs[h.label] = start(host_command(h, str(params), prof, log_trials), env, log)
        t0 = time.monotonic()
        ok, samples = wait_done(work, count, trials, {"logger": logger, **procs}, 120 + 2.0 * trials * count / 50,
                                lambda: sum(len(monitor.records[t]) for t in topics))
        wall = time.monotonic() - t0
        figures = {"logger": proc_figures(logger.pid)} if logger.poll() is None else {}
        figures.update({label: proc_figures(p.pid) for label, p in procs.items() if p.poll() is None})
    finally:
        for label in [x for x in procs if x.startswith("plants")] + [x for x in procs if x.startswith("learners")]:
            stop_process(procs[label], timeout=30)
        stop_process(logger, timeout=30)
        monitor.close()
    out = {"channels": count, "trials_per_channel": trials, "state_files": state_files, "log_trials": log_trials,
           "state_save_every": nodes[1].parameters["state_save_every"] if state_files else None,
           "learner_processes": processes,
           "plant_processes": processes, "executor": executor, "finished": ok, "wall_seconds": wall}
    out.update(bag_figures(work / "bag"))
    out["logger_drops"] = count * trials - out["trials_logged"]  # every plant published its trials (finished)
    out.update(logger_counts(work / "logger.log"))
    out["processes"] = len(figures)
    out["rss_mb_total"] = sum(r for r, _ in figures.values())
    out["rss_mb_per_channel"] = out["rss_mb_total"] / count
    out.update(steady(samples, count * trials))
    if profiles:
        out["profile"] = {exe: top_functions(path) for exe, path in profiles.items() if path.is_file()}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--counts", default="8,32,64", help="fleet sizes K, comma-separated")
    parser.add_argument("--trials", type=int, default=30, help="trials per channel")
    parser.add_argument("--samples", type=int, default=1000, help="samples N of every trial")
    parser.add_argument("--processes", type=int, default=2, help="learner (and plant) host processes")
    parser.add_argument("--executor", default="single", choices=("single", "multi", "events"),
                        help="executor of every host process (multi: 2 threads)")
    parser.add_argument("--variants", action="store_true",
                        help="also the largest K with P = 1 and 4, the other executors, without state files "
                             "and with a state file after every trial")
    parser.add_argument("--profile", action="store_true", help="cProfile host 0 of each kind (largest K)")
    parser.add_argument("--state-save-every", type=int, default=None,
                        help="learners' state_save_every (default: the fleet's, ilc_nodes.graph_spec)")
    args = parser.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench_fleet_") as tmp:
        tmp = pathlib.Path(tmp)
        env["ROS_LOG_DIR"] = str(tmp / "ros_log")
        k = np.arange(args.samples)
        reference = tmp / "reference.npy"
        np.save(reference, 0.5 * (1 - np.cos(2 * np.pi * k / args.samples)))  # the lag plant's shape at N samples
        every = args.state_save_every
        plan = [(c, args.processes, args.executor, False, True, every) for c in counts]
        if args.variants:
            big = counts[-1]
            plan += [(big, 1, args.executor, False, True, every), (big, 4, args.executor, False, True, every)]
            plan += [(big, args.processes, e, False, True, every)
                     for e in ("single", "multi", "events") if e != args.executor]
            plan.append((big, args.processes, args.executor, False, False, every))
            plan.append((big, args.processes, args.executor, False, True, 1))  # the single learner's default
        if args.profile:  # cProfile sees the Python executor
            plan.append((counts[-1], args.processes, "single", True, True, every))
        for i, (c, p, t, prof, state, n) in enumerate(plan):
            run = run_fleet(c, args.trials, reference, p, t, env, tmp / f"run{i}", prof, state, save_every=n)
            run["profiled"] = prof
            runs.append(run)
            saves = f", state file every {run['state_save_every']} trials" if state else ", no state files"
            print(f"bench_fleet: K={c} P={p} {t} executor{saves}"
                  f"{' (profiled)' if prof else ''}: {run.get('trials_per_second', 0):.0f} trials/s",
                  file=sys.stderr, flush=True)
    print(json.dumps({"samples": args.samples, "cores": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
                      "runs": runs}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
