"""Trial logger: records Trial / Feedforward / LearningStatus topics as raw CDR into an MCAP bag.

Subscriptions are raw (the CDR bytes are written without deserialising). Topics are given by
the ``topics`` parameter or, by default, every topic of the suite's three message types that
appears in the graph (re-checked every ``discovery_period`` s). A reader thread takes the messages
of every subscription (ilc_topics.thread_reader: no executor wake-up per message) and only queues
the bytes; a writer thread writes them (ilc_nodes.bag). The queue is bounded
(``queue_size`` messages, ``queue_bytes`` bytes): when it is full the reader waits and the
logger says so; the samples arriving meanwhile stay in the middleware (keep-all subscriptions,
see subscription_qos), none is dropped. Lost samples reported by the middleware are counted
and logged. A chunk is closed at least every ``flush_period`` s. SIGINT/SIGTERM first take every
sample the middleware received before the request (a second request cuts this short), wait (at most
``answer_timeout`` s) for the Feedforward and LearningStatus answering each recorded Trial while their
publishers are matched (ilc_nodes.answers: samples lost in the transport come again only with the
publisher's next heartbeat), then drain the queue and finalise the bag (summary, footer, metadata.yaml).

A write error (e.g. the disk is full) is logged at ERROR with the bag's path and the count of
lost messages; the bag is cut back to its last consistent chunk (ilc_nodes.bag), the reader
stops queueing (it never waits for a dead writer) and the node exits with status 1.

Parameters (ilc_topics.parameters; wrong types, ranges and unknown names are one-line errors):
see SPECS.
"""

from __future__ import annotations

import datetime
import queue
import sys
import threading
import time

from ilc_topics.node_main import StopRequests, run_node
from ilc_topics.parameters import Param, declare
from ilc_topics.thread_reader import ThreadReader
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ilc_nodes.answers import ANSWER_OFFSET, FEEDFORWARD, STATUS, TRIAL, Answers, namespace_of
from ilc_nodes.bag import COMPRESSION, BagWriteError, BagWriter, qos_yaml

TYPES = (TRIAL, FEEDFORWARD, STATUS)
# [s] the reader, woken by a message, lets this pass before it takes on: what comes meanwhile (the loop's
# next messages) is taken without a wake-up per message, which took CPU from the plant and the learner
# (docs/speed.md, 'The ROS loop'); the middleware's keep-all history holds it.
GATHER = 0.01
SPECS = [
    Param("output", "", "bag directory (must not exist or be empty); '' = ilc_log_<UTC time>"),
    Param("topics", [""], "topics to record; [''] = every Trial / Feedforward / LearningStatus topic discovered"),
    Param("compression", "zstd", "chunk compression", choices=tuple(COMPRESSION)),
    Param("chunk_size", 4 << 20, "chunk size", unit="bytes", above=0),
    Param("flush_period", 1.0, "longest time a chunk stays open", unit="s", above=0.0),
    Param("queue_size", 256, "write queue", unit="messages", above=0),
    Param("queue_bytes", 256 << 20, "write queue", unit="bytes", above=0),
    Param("discovery_period", 0.5, "topic discovery period", unit="s", above=0.0),
    Param("answer_timeout", 5.0, "at a stop, longest wait for the Feedforward / LearningStatus answering each "
          "recorded Trial (Fast DDS resends a lost sample with its next heartbeat: 3 s)", unit="s", minimum=0.0),
]


def subscription_qos(msgtype: str) -> QoSProfile:
    """Reliable, transient-local (the suite's publishers offer it: a late logger still gets their
    history), keep-all: a keep-last reader acknowledges a sample on arrival and then replaces it,
    unread, by a newer one while the callback waits for the writer thread (measured on a slow disk:
    159 of 300 trials kept with depth 100, no loss reported; tests/test_logger_completeness.py). A
    keep-all reader keeps every sample until it is taken and, at its resource limit (Fast DDS's
    default, 5000 samples), stops acknowledging, which holds the publisher back (measured: 6000
    samples sent to a callback stuck for 8 s all arrived, the writer waited; the plant's writer waits
    like that, ilc_topics.qos.AckWindow). Memory: up to that many samples per topic beyond the queue."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class TrialLoggerNode(Node):
    def __init__(self):
        super().__init__("trial_logger")
        v = declare(self, SPECS)
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d_%H%M%S")
        self.wanted = [t for t in v["topics"] if t]
        self.flush_period = v["flush_period"]
        self.queue_bytes = v["queue_bytes"]
        self.bag = BagWriter(v["output"] or f"ilc_log_{stamp}", compression=v["compression"],
                             chunk_size=v["chunk_size"])
        self.queue: queue.Queue = queue.Queue(maxsize=v["queue_size"])
        self._pending = 0  # bytes queued, bounded by queue_bytes
        self._pending_cond = threading.Condition()
        self.answer_timeout = v["answer_timeout"]
        self.subs: dict[str, object] = {}
        self.channels: dict[int, tuple[str, str]] = {}  # channel id -> (topic, msgtype)
        self.answers = Answers()
        self._answers_lock = threading.Lock()  # the reader records, the main thread asks what is owed
        self.lost = 0  # reported by the middleware
        self.unwritten = 0  # received but not in the bag (write error)
        self.received = 0
        self.last_received_ns = 0
        self.waits = 0
        self.max_fill = 0
        self._last_warn = 0.0
        self._stop = threading.Event()
        self.failed = threading.Event()  # the bag cannot be written any more
        self._writer = threading.Thread(target=self._write_loop, name="bag-writer", daemon=True)
        self._writer.start()
        self.reader = ThreadReader(self)
        self._reading = threading.Event()
        self._reading.set()
        self._reader_thread = threading.Thread(target=self._read_loop, name="bag-reader", daemon=True)
        self._reader_thread.start()
        self.create_timer(v["discovery_period"], self._discover)
        self._discover()
        self.get_logger().info(f"logging to {self.bag.directory} ({v['compression']}); "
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
        depth = {TRIAL: 10, FEEDFORWARD: 1}.get(msgtype, 100)
        offered = qos_yaml("reliable", "transient_local", depth)
        cid = self.bag.add_topic(topic, msgtype, offered)
        self.channels[cid] = (topic, msgtype)
        try:
            from rclpy.event_handler import SubscriptionEventCallbacks

            events = SubscriptionEventCallbacks(message_lost=lambda info, t=topic: self._on_lost(t, info))
        except ImportError:
            events = None
        try:
            self.subs[topic] = self.reader.subscribe(cls, topic, qos, raw=True, event_callbacks=events, key=cid)
        except Exception:  # message-lost events unsupported by this middleware: subscribe without them
            self.subs[topic] = self.reader.subscribe(cls, topic, qos, raw=True, key=cid)
        self.get_logger().info(f"recording {topic} [{msgtype}]")

    # --- reader thread ----------------------------------------------------------------------
    def _read_loop(self) -> None:
        try:
            while self._reading.is_set():
                for cid, data, info in self.reader.take(0.05, gather=GATHER):
                    self._on_message(cid, data, info)
        except Exception as exc:  # noqa: BLE001 - a dead reader must end the node, never record nothing quietly
            self.get_logger().error(f"the reader stopped: {type(exc).__name__}: {exc}; the logger stops")
            self.failed.set()

    def stop_reading(self) -> None:
        """End the reader thread (after the stop's drain; nothing is taken after it)."""
        self._reading.clear()
        self._reader_thread.join()

    def _on_message(self, cid: int, data: bytes, info: dict) -> None:
        self.received += 1
        self.last_received_ns = info["received_timestamp"]  # when the middleware got it (this clock)
        with self._answers_lock:
            self.answers.record(*self.channels[cid], data)
        if self.failed.is_set() or not self._reserve(len(data)):
            self.unwritten += 1
            return
        item = (cid, data, time.time_ns())
        try:
            self.queue.put_nowait(item)
        except queue.Full:
            self._back_pressure("messages")
            while not self._put(item, timeout=0.1):
                if self.failed.is_set():  # the writer is gone: never wait for it
                    self.unwritten += 1
                    return
        self.max_fill = max(self.max_fill, self.queue.qsize())

    def _reserve(self, size: int) -> bool:
        """Wait until ``size`` more bytes fit in the queue; False if the writer failed meanwhile."""
        def fits() -> bool:
            return self.failed.is_set() or not self._pending or self._pending + size <= self.queue_bytes

        with self._pending_cond:
            if not fits():
                self._back_pressure("bytes")
                self._pending_cond.wait_for(fits)
            if self.failed.is_set():
                return False
            self._pending += size
            return True

    def _put(self, item, timeout: float) -> bool:
        try:
            self.queue.put(item, timeout=timeout)
            return True
        except queue.Full:
            return False

    def _back_pressure(self, what: str) -> None:
        # The reader waits for the writer: DDS (reliable) holds further samples meanwhile.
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

    def owed(self) -> dict[tuple[str, str], list[int]]:
        """The answers to recorded trials not recorded yet, on topics with a matched publisher."""
        answering = {(namespace_of(topic), msgtype) for topic, msgtype in self.channels.values()
                     if msgtype in ANSWER_OFFSET and self.subs[topic].get_publisher_count() > 0}
        with self._answers_lock:
            return self.answers.owed(answering)

    # --- writer thread --------------------------------------------------------------------
    def _write_loop(self) -> None:
        try:
            self._write_until_stopped()
        except BagWriteError as exc:
            self._on_write_error(exc)

    def _write_until_stopped(self) -> None:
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

    def _on_write_error(self, exc: BagWriteError) -> None:
        """Stop queueing, count what never reaches the bag, say so at ERROR; main() then exits 1."""
        with self._pending_cond:
            self.failed.set()
            self._pending_cond.notify_all()
        queued = self._discard_queue()
        self.unwritten += exc.lost + queued
        self.get_logger().error(f"{exc}; {queued} queued message(s) lost too ({self.unwritten} so far); "
                                "the logger stops")

    def _discard_queue(self) -> int:
        n = 0
        while True:
            try:
                self.queue.get_nowait()
                n += 1
            except queue.Empty:
                return n

    def finish(self) -> None:
        self.stop_reading()
        self._stop.set()
        self._writer.join()
        try:
            self.bag.close()
        except BagWriteError as exc:
            self.get_logger().error(str(exc))
        self.unwritten += self._discard_queue()  # only after a write error: the writer took all otherwise
        counts = ", ".join(f"{t}: {e['count']}" for t, e in self.bag.topics.items())
        state = f"closed after a write error ({self.bag.error})" if self.bag.error else "finalised"
        print(f"[trial_logger] bag {self.bag.directory} {state}: {self.bag.message_count} messages "
              f"({counts}); {self.bag.bytes_written / 1e6:.1f} MB; max queue {self.max_fill}, "
              f"back-pressure waits {self.waits}, lost {self.lost}, not written {self.unwritten}",
              file=sys.stderr, flush=True)


def main(args=None):
    # Own SIGINT/SIGTERM handling: on a stop request the logger first takes every sample the
    # middleware has already received (acknowledged to the publisher), then finalises the bag;
    # a second request ends the drain at once.
    stop = StopRequests(interrupting=False)

    def spin(node: TrialLoggerNode) -> int:
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        stop.spin(executor, node.failed.is_set)
        if not node.failed.is_set():
            stop_ns = time.time_ns()
            await_answers(executor, node, stop.again)
            drain(executor, node, stop_ns, stop.again)
        return 1 if node.failed.is_set() else 0

    sys.exit(run_node("trial_logger", TrialLoggerNode, spin, finish=TrialLoggerNode.finish, args=args, stop=stop))


def await_answers(executor, node, again: threading.Event) -> None:
    """Spin until every recorded trial's answers are recorded (TrialLoggerNode.owed), for at most the node's
    answer_timeout [s], or until ``again`` is set; say what is missing if they do not all come."""
    owed, start = node.owed(), time.monotonic()
    if not owed or node.answer_timeout <= 0:
        return
    node.get_logger().info(f"stop: waiting up to {node.answer_timeout:g} s for {sum(map(len, owed.values()))} "
                           "answer(s) to recorded trials (a lost sample comes again with its publisher's heartbeat)")
    while owed and not again.is_set() and time.monotonic() - start < node.answer_timeout:
        executor.spin_once(timeout_sec=0.05)
        owed = node.owed()
    waited = time.monotonic() - start
    if owed:
        missing = "; ".join(f"{len(k)} {msgtype.rsplit('/', 1)[1]} of {ns or '/'} (trial {k[0]} .. {k[-1]})"
                            for (ns, msgtype), k in sorted(owed.items()))
        node.get_logger().warning(f"stop: after {waited:.1f} s still not recorded: {missing}")
    else:
        node.get_logger().info(f"stop: every answer recorded after {waited:.1f} s")


def drain(executor, node, stop_ns: int, again: threading.Event, quiet: float = 0.15) -> None:
    """Take every sample the middleware received before ``stop_ns`` (its reception time on this
    machine's clock [ns]; acknowledged to the publisher, so nobody resends it): the drain ends once
    no such sample was taken for ``quiet`` s [s], however long the backlog (a slow disk), or at once
    when ``again`` is set. Samples received later are recorded while it lasts, never waited for (a
    live publisher does not hold the logger up)."""
    last = time.monotonic()
    while not again.is_set() and time.monotonic() - last < quiet:
        before = node.received
        executor.spin_once(timeout_sec=quiet / 3)
        if node.received != before and node.last_received_ns < stop_ns:
            last = time.monotonic()


if __name__ == "__main__":
    main()
