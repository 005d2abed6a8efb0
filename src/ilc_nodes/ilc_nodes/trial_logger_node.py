"""Trial logger: records Trial / Feedforward / LearningStatus topics as raw CDR into an MCAP bag.

Subscriptions are raw (the CDR bytes are written without deserialising). Topics are given by
the ``topics`` parameter or, by default, every topic of the suite's three message types that
appears in the graph (re-checked every ``discovery_period`` s). The subscription callback only
queues the bytes; a writer thread writes them (ilc_nodes.bag). The queue is bounded
(``queue_size`` messages, ``queue_bytes`` bytes): when it is full the callback waits, which back-pressures DDS
(reliable QoS), and the logger says so; lost samples reported by the middleware are counted
and logged. A chunk is closed at least every ``flush_period`` s. SIGINT/SIGTERM drain the queue
and finalise the bag (summary, footer, metadata.yaml).

Parameters: output (bag directory; default ilc_log_<UTC time>), topics (string array),
compression (zstd|lz4|none), chunk_size [bytes], flush_period [s], queue_size [messages],
queue_bytes [bytes], discovery_period [s].
"""

from __future__ import annotations

import datetime
import queue
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ilc_nodes.bag import BagWriter, qos_yaml

TYPES = ("ilc_msgs/msg/Trial", "ilc_msgs/msg/Feedforward", "ilc_msgs/msg/LearningStatus")


def subscription_qos(msgtype: str) -> QoSProfile:
    # Transient-local (the suite's publishers offer it): a late logger still gets their history;
    # deep reader queues absorb bursts while the writer thread is busy.
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class TrialLoggerNode(Node):
    def __init__(self):
        super().__init__("trial_logger")
        p = self.declare_parameter
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d_%H%M%S")
        output = p("output", f"ilc_log_{stamp}").value
        self.wanted = [t for t in p("topics", [""]).value if t]
        compression = p("compression", "zstd").value
        chunk_size = int(p("chunk_size", 4 << 20).value)
        self.flush_period = float(p("flush_period", 1.0).value)
        queue_size = int(p("queue_size", 256).value)
        discovery_period = float(p("discovery_period", 0.5).value)
        self.bag = BagWriter(output, compression=compression, chunk_size=chunk_size)
        self.queue_bytes = int(p("queue_bytes", 256 << 20).value)
        self.queue: queue.Queue = queue.Queue(maxsize=max(1, queue_size))
        self._pending = 0  # bytes queued, bounded by queue_bytes
        self._pending_cond = threading.Condition()
        self.subs: dict[str, object] = {}
        self.lost = 0
        self.received = 0
        self.waits = 0
        self.max_fill = 0
        self._last_warn = 0.0
        self._stop = threading.Event()
        self._writer = threading.Thread(target=self._write_loop, name="bag-writer", daemon=True)
        self._writer.start()
        self.create_timer(discovery_period, self._discover)
        self._discover()
        self.get_logger().info(f"logging to {self.bag.directory} ({compression}); "
                               f"topics: {', '.join(self.wanted) if self.wanted else 'discover ' + ', '.join(TYPES)}")

    # --- discovery and subscriptions ------------------------------------------------------
    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs:
                continue
            if self.wanted and topic not in self.wanted and topic.lstrip("/") not in self.wanted:
                continue
            for msgtype in types:
                if msgtype in TYPES:
                    self._subscribe(topic, msgtype)
                    break

    def _subscribe(self, topic: str, msgtype: str) -> None:
        import ilc_msgs.msg

        cls = getattr(ilc_msgs.msg, msgtype.rsplit("/", 1)[1])
        qos = subscription_qos(msgtype)
        depth = {"ilc_msgs/msg/Trial": 10, "ilc_msgs/msg/Feedforward": 1}.get(msgtype, 100)
        offered = qos_yaml("reliable", "transient_local", depth)
        cid = self.bag.add_topic(topic, msgtype, offered)
        kw = {}
        try:
            from rclpy.event_handler import SubscriptionEventCallbacks

            kw["event_callbacks"] = SubscriptionEventCallbacks(
                message_lost=lambda info, t=topic: self._on_lost(t, info))
        except ImportError:
            pass
        try:
            self.subs[topic] = self.create_subscription(cls, topic, lambda data, c=cid: self._on_message(c, data),
                                                        qos, raw=True, **kw)
        except Exception:  # message-lost events unsupported by this middleware: subscribe without them
            kw.pop("event_callbacks", None)
            self.subs[topic] = self.create_subscription(cls, topic, lambda data, c=cid: self._on_message(c, data),
                                                        qos, raw=True)
        self.get_logger().info(f"recording {topic} [{msgtype}]")

    # --- callbacks: wiring only ---------------------------------------------------------------
    def _on_message(self, cid: int, data: bytes) -> None:
        self.received += 1
        item = (cid, data, time.time_ns())
        with self._pending_cond:
            if self._pending and self._pending + len(data) > self.queue_bytes:
                self._back_pressure("bytes")
                self._pending_cond.wait_for(lambda: not self._pending or self._pending + len(data) <= self.queue_bytes)
            self._pending += len(data)
        try:
            self.queue.put_nowait(item)
        except queue.Full:
            self._back_pressure("messages")
            self.queue.put(item)
        self.max_fill = max(self.max_fill, self.queue.qsize())

    def _back_pressure(self, what: str) -> None:
        # The callback waits for the writer: DDS (reliable) holds further samples meanwhile.
        self.waits += 1
        now = time.monotonic()
        if now - self._last_warn > 1.0:
            self._last_warn = now
            self.get_logger().warning(f"back-pressure: write queue full ({self.queue.maxsize} messages / "
                                      f"{self.queue_bytes >> 20} MiB); waiting for the writer ({self.waits} waits)")

    def _on_lost(self, topic: str, info) -> None:
        n = int(getattr(info, "total_count_change", 1) or 1)
        self.lost += n
        self.get_logger().error(f"{n} message(s) lost on {topic} (middleware report; {self.lost} in total)")

    # --- writer thread --------------------------------------------------------------------
    def _write_loop(self) -> None:
        last_flush = time.monotonic()
        dirty = False
        while True:
            try:
                cid, data, t_ns = self.queue.get(timeout=0.05)
                self.bag.write(cid, data, t_ns)
                dirty = True
                with self._pending_cond:
                    self._pending -= len(data)
                    self._pending_cond.notify_all()
            except queue.Empty:
                if self._stop.is_set():
                    break
            if dirty and time.monotonic() - last_flush >= self.flush_period:
                self.bag.flush()
                last_flush, dirty = time.monotonic(), False

    def finish(self) -> None:
        self._stop.set()
        self._writer.join()
        self.bag.close()
        counts = ", ".join(f"{t}: {e['count']}" for t, e in self.bag.topics.items())
        print(f"[trial_logger] bag {self.bag.directory} finalised: {self.bag.message_count} messages "
              f"({counts}); {self.bag.bytes_written / 1e6:.1f} MB; max queue {self.max_fill}, "
              f"back-pressure waits {self.waits}, lost {self.lost}", file=sys.stderr, flush=True)


def main(args=None):
    # Own SIGINT/SIGTERM handling: on a stop request the logger first takes every sample the
    # middleware has already received (acknowledged to the publisher), then finalises the bag.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    code = 0
    try:
        node = TrialLoggerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        drain(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as exc:
        print(f"trial_logger: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.finish()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    sys.exit(code)


def drain(executor, node, quiet: float = 0.15, limit: float = 1.5) -> None:
    """Keep taking messages until none arrived for ``quiet`` s (at most ``limit`` s: a live
    publisher does not hold the logger up)."""
    end = time.monotonic() + limit
    last, quiet_until = node.received, time.monotonic() + quiet
    while time.monotonic() < min(quiet_until, end):
        executor.spin_once(timeout_sec=0.05)
        if node.received != last:
            last, quiet_until = node.received, time.monotonic() + quiet


if __name__ == "__main__":
    main()
