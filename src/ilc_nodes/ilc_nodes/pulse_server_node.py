"""Pulse server: the design_pulse service (ilc_msgs/srv/DesignPulse) over ilc_core.pulse.request.

Each request is answered on one of ``workers + threads`` executor threads (a reentrant callback group on a
multi-threaded executor). What needs no design is answered at once on any of them: invalid requests (field
bounds first, then validation), cache hits and requests the size model refuses (ilc_core.pulse.budget).
At most ``workers`` designs run at a time, each in its own worker process that is terminated past
``time_budget`` or its memory limit (``memory_fraction`` of the available memory); a design request
beyond them is answered at once with success=false, "busy: N designs running, retry later". The service
queue holds ``queue_depth`` requests, so a burst is answered, never dropped. Long designs log their
progress (started, each stage, done in X s) in the server log; there is no action interface.

Parameters (``PARAMETERS``; read-only, unknown names refused, a bad value ends start-up with one line):
threads, workers, time_budget [s], memory_fraction, queue_depth, cache, cache_max_mb [MB].
"""

from __future__ import annotations

import itertools
import sys
import threading
import time

from ilc_topics.node_main import run_node
from ilc_topics.parameters import Param, declare
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from ilc_nodes.pulse_msgs import fill_response, to_pulse_request

PARAMETERS = [
    Param("threads", 2, "executor threads for requests that need no design (invalid, cached, refused), on top "
          "of the design workers", minimum=1, maximum=64),
    Param("workers", 2, "designs running at the same time, each in its own process; more are answered busy",
          minimum=1, maximum=64),
    Param("time_budget", 120.0, "wall time one design may take: predicted longer is refused, running longer is "
          "abandoned", unit="s", above=0.0),
    Param("memory_fraction", 0.25, "share of the available memory one design may use (predicted and enforced)",
          above=0.0, maximum=1.0),
    Param("queue_depth", 100, "requests the service queue holds (a burst beyond the executor threads waits "
          "there)", minimum=1, maximum=10_000),
    Param("cache", True, "answer repeated requests from the on-disk design cache"),
    Param("cache_max_mb", 256.0, "size cap of the design cache, oldest entries pruned first", unit="MB",
          minimum=0.0),
]
LOG_CHARS = 400  # a log line quotes at most this much of a response message


class PulseServerNode(Node):
    def __init__(self):
        super().__init__("pulse_server")
        from ilc_msgs.srv import DesignPulse

        self.params = declare(self, PARAMETERS)
        self.threads = self.params["threads"] + self.params["workers"]
        self._slots = threading.BoundedSemaphore(self.params["workers"])
        self._running = 0
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        _load_designer()
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.params["queue_depth"],
                         reliability=ReliabilityPolicy.RELIABLE)
        self.create_service(DesignPulse, "design_pulse", self._on_request, qos_profile=qos,
                            callback_group=ReentrantCallbackGroup())
        p = self.params
        self.get_logger().info(f"design_pulse ready ({p['workers']} design workers, {p['threads']} more threads, "
                               f"time budget {p['time_budget']:g} s, memory {p['memory_fraction']:.0%} of available, "
                               f"queue {p['queue_depth']}, cache {'on' if p['cache'] else 'off'})")

    def _on_request(self, request, response):
        from ilc_core.pulse.request import PulseRequestError, failure

        t0 = time.perf_counter()
        ident = next(self._ids)
        try:
            result = self._answer(ident, to_pulse_request(request))
        except PulseRequestError as exc:
            result = failure(f"invalid request: {exc}", seconds=time.perf_counter() - t0)
        except Exception as exc:  # design_pulse should not raise; never let a request kill the node
            result = failure(f"internal error: {type(exc).__name__}: {exc}", seconds=time.perf_counter() - t0)
        fill_response(result, response)
        text = _short(response.message)
        if response.success:
            self.get_logger().info(f"design_pulse #{ident} {request.method}: {text} ({response.solve_seconds:.3f} s)")
        else:
            self.get_logger().warning(f"design_pulse #{ident} refused: {text}")
        return response

    def _answer(self, ident: int, pulse_request) -> dict:
        """Answer without a worker slot when no design is needed; else design in a slot, or answer busy."""
        from ilc_core.pulse import budget
        from ilc_core.pulse import cache as pulse_cache
        from ilc_core.pulse.request import design_pulse, failure

        resolved = pulse_request.validate()  # the specific reason at once (PulseRequestError), before any slot
        p = self.params
        if p["cache"] and pulse_cache.load(pulse_cache.request_key(pulse_request)) is not None:
            return design_pulse(pulse_request, cache=True)
        try:
            budget.check(resolved, p["time_budget"], p["memory_fraction"])
        except budget.BudgetError as exc:
            return failure(str(exc), resolved.sample_time)
        if not self._slots.acquire(blocking=False):
            with self._lock:
                running = self._running
            return failure(f"busy: {running} designs running, retry later")
        with self._lock:
            self._running += 1
        log = self.get_logger()
        try:
            t0 = time.perf_counter()
            result = design_pulse(pulse_request, cache=p["cache"], time_budget=p["time_budget"],
                                  memory_fraction=p["memory_fraction"], cache_max_bytes=p["cache_max_mb"] * 1e6,
                                  progress=lambda text: log.info(f"design_pulse #{ident}: {_short(text)}"))
            if not result.get("cached"):
                log.info(f"design_pulse #{ident}: done in {time.perf_counter() - t0:.2f} s")
            return result
        finally:
            with self._lock:
                self._running -= 1
            self._slots.release()


def _short(text: str) -> str:
    return text if len(text) <= LOG_CHARS else f"{text[:LOG_CHARS]}... ({len(text)} characters)"


def _load_designer() -> None:
    """Import the designer, read the default preset and start the design worker server once."""
    from ilc_core.pulse import budget, design  # noqa: F401
    from ilc_core.pulse.presets import DEFAULT_PRESET
    from ilc_core.pulse.request import PulseRequest

    PulseRequest(method="nominal", plant_preset=DEFAULT_PRESET).validate()
    budget.warm_up()


def _spin(node: PulseServerNode) -> None:
    executor = MultiThreadedExecutor(num_threads=node.threads)
    executor.add_node(node)
    executor.spin()


def main(args=None):
    sys.exit(run_node("pulse_server", PulseServerNode, _spin, args=args))


if __name__ == "__main__":
    main()
