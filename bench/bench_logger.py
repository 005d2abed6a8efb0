"""Trial logger benchmark (issue 15, logger row); prints ONE JSON object.

The same pre-serialised 100 000-sample Trial messages (2.4 MB each; reference and input repeat
from trial to trial, the output carries fresh noise as a real plant's does) go through:

1. ``raw_file``: one ``write`` per message to a plain file, then fsync (the disk's ceiling).
2. ``mcap_writer``: the mcap library's ``Writer`` with the chunk compressor the logger used
   before (zstd level 1, LDM, 4 MiB chunks), messages added one by one, file fsynced; the
   baseline of the bag writer.
3. ``bag_writer``: ``ilc_nodes.bag.BagWriter`` (what the logger's writer thread runs), in process.
4. ``dds``: a bare raw subscriber process that only counts the bytes (the transport's ceiling:
   Fast DDS on localhost, reliable). The publisher lets at most ``--window`` messages go
   unacknowledged, through the plant's own ``AckWindow`` (default TRIAL_QOS depth, as a plant).
5. ``logger``: the real ``trial_logger`` process, from the first publish until the bag is
   finalised (SIGINT, summary, footer, fsync: its "finalised" line), and the drops (published
   minus in the bag); ``stop_seconds``: SIGINT -> finalised, ``exit_seconds``: -> process exit.

For 4 and 5 the same process is also started and stopped without messages (``*_idle``): its
CPU seconds are subtracted to give ``mb_per_cpu_second_net``, the subscriber's cost per message.

Every stage also reports the CPU seconds it cost (``cpu_seconds``: this process, i.e. the
writer stages and the publisher; ``child_cpu_seconds``: the subscriber or logger process): on
a shared machine the wall-clock rates vary with the load, the CPU cost much less. Each stage
publishes on a fresh topic (the publisher's transient-local history must not reach the next).
MB are 10^6 bytes of message payload (CDR). Usage:
python bench/bench_logger.py [--trials K] [--samples N] [--compression zstd|lz4|none] [--repeat R] [--window W]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from ilc_topics.qos import TRIAL_QOS, AckWindow

from ilc_nodes.graph import free_domain_id

COUNTER = r"""
import sys, threading, time, rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ilc_msgs.msg import Trial
rclpy.init()
node = rclpy.create_node("bench_counter")
want = int(sys.argv[1]); got = [0, 0, None]
topic = sys.argv[2]
def on(data):
    got[2] = got[2] or time.perf_counter()
    got[0] += 1; got[1] += len(data)
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(Trial, topic, on, qos, raw=True)
while got[0] < want:
    rclpy.spin_once(node, timeout_sec=0.1)
print(got[0], got[1], flush=True)
"""


def payloads(n_samples: int, count: int) -> list[bytes]:
    from ilc_topics.validation import to_array
    from rclpy.serialization import serialize_message

    from ilc_msgs.msg import Trial

    rng = np.random.default_rng(0)
    k = np.arange(n_samples)
    base = Trial()
    base.plant, base.sample_time = "bench", 1e-5
    base.reference = to_array(np.sin(2 * np.pi * k / n_samples))
    base.input = to_array(np.cos(2 * np.pi * k / n_samples))
    out = []
    for j in range(count):
        base.trial = base.feedforward_trial = j
        base.output = to_array(np.sin(2 * np.pi * k / n_samples) + 1e-4 * rng.standard_normal(n_samples))
        out.append(serialize_message(base))
    return out


def raw_file(data: list[bytes], path: pathlib.Path) -> dict:
    t0 = time.perf_counter()
    with open(path, "wb") as fh:
        for d in data:
            fh.write(d)
        fh.flush()
        os.fsync(fh.fileno())
    return {"seconds": time.perf_counter() - t0, "file_mb": path.stat().st_size / 1e6}


def mcap_writer(data: list[bytes], path: pathlib.Path, compression: str) -> dict:
    import mcap.writer
    import zstandard
    from mcap.writer import CompressionType, Writer

    class Level1Ldm:  # the chunk compressor ilc_nodes.bag installed into mcap.writer before
        params = zstandard.ZstdCompressionParameters.from_level(1, window_log=22, enable_ldm=True)

        def compress(self, chunk):
            return zstandard.ZstdCompressor(compression_params=self.params).compress(chunk)

    saved = mcap.writer.zstandard
    mcap.writer.zstandard = Level1Ldm()
    try:
        t0 = time.perf_counter()
        with open(path, "wb") as fh:
            w = Writer(fh, chunk_size=4 << 20, compression={"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                                                            "none": CompressionType.NONE}[compression])
            w.start(profile="ros2")
            sid = w.register_schema("ilc_msgs/msg/Trial", "ros2msg", b"")
            cid = w.register_channel("/bench/trial", "cdr", sid)
            for j, d in enumerate(data):
                w.add_message(cid, log_time=j, data=d, publish_time=j, sequence=j)
            w.finish()
            fh.flush()
            os.fsync(fh.fileno())
        return {"seconds": time.perf_counter() - t0, "file_mb": path.stat().st_size / 1e6}
    finally:
        mcap.writer.zstandard = saved


def bag_writer(data: list[bytes], directory: pathlib.Path, compression: str) -> dict:
    from ilc_nodes.bag import BagWriter, read_bag

    t0, cpu0 = time.perf_counter(), time.process_time()
    w = BagWriter(directory, compression=compression)
    cid = w.add_topic("/bench/trial", "ilc_msgs/msg/Trial")
    for j, d in enumerate(data):
        w.write(cid, d, j)
    w.close()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    back = read_bag(directory).messages  # checked, not timed
    return {"seconds": seconds, "cpu_seconds": cpu,
            "file_mb": sum(f.stat().st_size for f in directory.glob("*.mcap")) / 1e6,
            "read_back_identical": [m.data for m in back] == data}


def publish_all(monitor, topic: str, data: list[bytes], window: int) -> float:
    """Publish ``data`` as a plant does: through an AckWindow of ``window`` unacknowledged messages."""
    from ilc_msgs.msg import Trial

    pub = monitor.publisher(topic, Trial, TRIAL_QOS)
    acks = AckWindow(pub, window, timeout=60.0, logger=monitor.node.get_logger())
    t0 = time.perf_counter()
    for j, d in enumerate(data):
        acks.wait(f"message {j}")
        pub.publish(d)
    pub.wait_for_all_acked()
    return t0


def wait_matched(monitor, topic: str) -> None:
    from ilc_msgs.msg import Trial

    pub = monitor.publisher(topic, Trial, TRIAL_QOS)
    monitor.wait_for(lambda: pub.get_subscription_count() > 0, 60, f"a subscription of {topic}")
    time.sleep(0.5)


def dds(data: list[bytes], env: dict, monitor, window: int, topic: str) -> dict:
    p = subprocess.Popen([sys.executable, "-c", COUNTER, str(len(data)), topic], env=env, stdout=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        wait_matched(monitor, topic)
        t0 = publish_all(monitor, topic, data, window)
        out, _ = p.communicate(timeout=120)
        seconds = time.perf_counter() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    count, nbytes = (int(v) for v in out.split())
    return {"seconds": seconds, "received": count, "received_mb": nbytes / 1e6}


def logger(data: list[bytes], env: dict, monitor, window: int, work: pathlib.Path, compression: str,
           topic: str) -> dict:
    from ilc_nodes.bag import read_bag
    from ilc_nodes.graph import node_command, ros_args

    out = work / "logger_bag"
    log = work / "logger.log"
    with open(log, "w") as fh:
        p = subprocess.Popen(node_command("trial_logger") + ros_args("", {
            "output": str(out), "compression": compression, "topics": [topic]}),
            env=env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_matched(monitor, topic)
        t0 = publish_all(monitor, topic, data, window)
        t_acked = time.perf_counter()
        os.killpg(p.pid, signal.SIGINT)
        while p.poll() is None and "finalised" not in log.read_text():  # the logger's last line
            time.sleep(0.005)
        t_done = time.perf_counter()
        code = p.wait(120)
        t_exit = time.perf_counter()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    res = read_bag(out)
    logged = [m.data for m in res.messages if m.topic == topic]
    text = log.read_text()
    return {"seconds": t_done - t0, "delivery_seconds": t_acked - t0, "stop_seconds": t_done - t_acked,
            "exit_seconds": t_exit - t_done, "exit_status": code,
            "logged": len(logged), "dropped": len(data) - len(logged), "identical": logged == data,
            "bag_complete": res.complete, "file_mb": sum(f.stat().st_size for f in out.glob("*.mcap")) / 1e6,
            "back_pressure_waits": int(text.split("back-pressure waits ")[1].split(",")[0])
            if "back-pressure waits " in text else None}


def timed(stage, *args) -> dict:
    """Run a stage; add the CPU seconds it cost this process and the child processes it reaped."""
    before, children = time.process_time(), resource.getrusage(resource.RUSAGE_CHILDREN)
    out = stage(*args)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    out.setdefault("cpu_seconds", time.process_time() - before)
    out["child_cpu_seconds"] = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
    return out


def idle(command: list[str], env: dict, monitor, topic: str) -> dict:
    """Start a subscriber process, wait until it matches, stop it: its start-up and shut-down cost."""
    p = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    try:
        wait_matched(monitor, topic)
    finally:
        os.killpg(p.pid, signal.SIGINT)
        p.wait(60)
    return {"seconds": math.nan}


def summary(runs: list[dict], mb: float) -> dict:
    rates = [mb / r["seconds"] for r in runs]
    out = {"mb_per_second": statistics.median(rates), "mb_per_second_runs": [round(r, 1) for r in rates]}
    for key in ("cpu_seconds", "child_cpu_seconds"):
        out[key] = statistics.median(r[key] for r in runs)
    for key, value in runs[-1].items():
        if key not in ("seconds", "cpu_seconds", "child_cpu_seconds"):
            out[key] = value
    if "delivery_seconds" in runs[0]:
        out["mb_per_second_delivery"] = statistics.median(mb / r["delivery_seconds"] for r in runs)
        out["stop_seconds"] = statistics.median(r["stop_seconds"] for r in runs)  # SIGINT -> bag finalised
        out["exit_seconds"] = statistics.median(r["exit_seconds"] for r in runs)  # finalised -> process exit
    if "dropped" in runs[0]:
        out["dropped"] = sum(r["dropped"] for r in runs)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--compression", default="zstd", choices=("zstd", "lz4", "none"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--window", type=int, default=TRIAL_QOS.depth,
                    help="unacknowledged messages the publisher allows (default: the plant's, TRIAL_QOS depth)")
    args = ap.parse_args()
    from ilc_nodes.graph import node_command, ros_args
    from ilc_nodes.monitor import Monitor

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = free_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    data = payloads(args.samples, args.trials)
    mb = sum(map(len, data)) / 1e6
    runs: dict[str, list] = {k: [] for k in ("raw_file", "mcap_writer", "bag_writer", "dds", "logger", "dds_idle",
                                             "logger_idle")}
    with tempfile.TemporaryDirectory(prefix="bench_logger_") as tmp:
        work = pathlib.Path(tmp)
        env["ROS_LOG_DIR"] = os.environ["ROS_LOG_DIR"] = str(work / "ros_log")
        monitor = Monitor(domain, "bench_publisher")
        try:
            for r in range(args.repeat):  # interleaved: every stage sees the same machine load
                d = work / str(r)
                d.mkdir()
                runs["raw_file"].append(timed(raw_file, data, d / "raw.bin"))
                runs["mcap_writer"].append(timed(mcap_writer, data, d / "baseline.mcap", args.compression))
                runs["bag_writer"].append(timed(bag_writer, data, d / "bag", args.compression))
                runs["dds"].append(timed(dds, data, env, monitor, args.window, f"/bench/dds_{r}"))
                runs["logger"].append(timed(logger, data, env, monitor, args.window, d, args.compression,
                                            f"/bench/logger_{r}"))
                runs["dds_idle"].append(timed(idle, [sys.executable, "-c", COUNTER, "1", f"/bench/idle_{r}"], env,
                                              monitor, f"/bench/idle_{r}"))
                runs["logger_idle"].append(timed(idle, node_command("trial_logger") + ros_args("", {
                    "output": str(d / "idle_bag"), "topics": [f"/bench/idle_logger_{r}"]}), env, monitor,
                    f"/bench/idle_logger_{r}"))
                for f in d.rglob("*.*"):
                    f.unlink()  # keep the temporary disk use to one run
        finally:
            monitor.close()
    stages = {k: summary(v, mb) for k, v in runs.items() if not k.endswith("_idle")}
    for k in ("dds", "logger"):  # the subscriber's CPU for the messages alone, net of start-up and shut-down
        net = [r["child_cpu_seconds"] - i["child_cpu_seconds"] for r, i in zip(runs[k], runs[f"{k}_idle"])]
        stages[k]["idle_child_cpu_seconds"] = statistics.median(i["child_cpu_seconds"] for i in runs[f"{k}_idle"])
        stages[k]["mb_per_cpu_second_net"] = statistics.median(mb / max(n, 1e-3) for n in net)
    for k in ("raw_file", "mcap_writer", "bag_writer"):
        stages[k]["mb_per_cpu_second"] = mb / max(stages[k]["cpu_seconds"], 1e-3)
    out = {"bench": "logger", "cpu_count": os.cpu_count(), "load_average": os.getloadavg()[0],
           "trials": args.trials, "samples": args.samples, "message_bytes": len(data[0]), "payload_mb": mb,
           "compression": args.compression, "repeat": args.repeat, **stages,
           "target": {"logger_mb_per_second": 150, "dropped": 0},
           "meets": stages["logger"]["mb_per_second"] >= 150 and stages["logger"]["dropped"] == 0}
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
