"""Pulse server: the design_pulse service (ilc_msgs/srv/DesignPulse) over ilc_core.pulse.request.

Requests run in a reentrant callback group on a multi-threaded executor, so a long SDP solve
does not block other requests (a cached or invalid one is answered at once). Invalid requests
get success=false and the specific reason; the node never dies on bad input. The design modules
(without cvxpy) and the default preset are loaded at start-up, so answers that need no SDP (a
Theorem 1 request on a polytope that is not quadratically stable, a cache hit) come at once
from the first request on.
Parameters: threads (executor threads, default 4), cache (use the on-disk design cache).
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from ilc_nodes.pulse_msgs import fill_response, to_pulse_request


class PulseServerNode(Node):
    def __init__(self):
        super().__init__("pulse_server")
        from ilc_msgs.srv import DesignPulse

        self.threads = int(self.declare_parameter("threads", 4).value)
        self.use_cache = bool(self.declare_parameter("cache", True).value)
        _load_designer()
        self.create_service(DesignPulse, "design_pulse", self._on_request, callback_group=ReentrantCallbackGroup())
        cache = "on" if self.use_cache else "off"
        self.get_logger().info(f"design_pulse ready ({self.threads} threads, cache {cache})")

    def _on_request(self, request, response):
        from ilc_core.pulse.request import PulseRequestError, design_pulse, failure

        t0 = time.perf_counter()
        try:
            pulse_request = to_pulse_request(request)
            pulse_request.validate()  # the specific reason at once, before any solver is loaded
            result = design_pulse(pulse_request, cache=self.use_cache)
        except PulseRequestError as exc:
            result = failure(f"invalid request: {exc}", seconds=time.perf_counter() - t0)
        except Exception as exc:  # design_pulse should not raise; never let a request kill the node
            result = failure(f"internal error: {type(exc).__name__}: {exc}", seconds=time.perf_counter() - t0)
        fill_response(result, response)
        if response.success:
            self.get_logger().info(f"design_pulse {request.method}: {response.message} "
                                   f"({response.solve_seconds:.3f} s)")
        else:
            self.get_logger().error(f"design_pulse {request.method!r} rejected: {response.message}")
        return response


def _load_designer() -> None:
    """Import the designer and read the default preset once (the SDP solvers stay lazy)."""
    from ilc_core.pulse import design  # noqa: F401
    from ilc_core.pulse.presets import DEFAULT_PRESET
    from ilc_core.pulse.request import PulseRequest

    PulseRequest(method="nominal", plant_preset=DEFAULT_PRESET).validate()


def main(args=None):
    rclpy.init(args=args)
    node = None
    try:
        node = PulseServerNode()
        executor = MultiThreadedExecutor(num_threads=max(2, node.threads))
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    sys.exit(0)


if __name__ == "__main__":
    main()
