"""An in-process ROS observer on its own context: records messages, publishes, calls services.

Used by `ilc demo`, the benchmark and the integration tests (a real rclpy participant, not a
mock). It spins in a background thread; ``records[topic]`` holds (receive time, message).
"""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor


class Monitor:
    def __init__(self, domain_id: int, name: str = "ilc_monitor"):
        self.context = rclpy.Context()
        rclpy.init(args=["--ros-args"], context=self.context, domain_id=int(domain_id))
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.records: dict[str, list] = {}
        self.pubs: dict[str, object] = {}
        self.subs: dict[str, object] = {}
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us
                break

    def subscribe(self, topic: str, msg_type, qos, raw: bool = False, callback=None):
        self.records.setdefault(topic, [])

        def on_msg(msg):
            t = time.perf_counter()
            with self.lock:
                self.records[topic].append((t, msg))
            if callback is not None:
                callback(t, msg)

        self.subs[topic] = self.node.create_subscription(msg_type, topic, on_msg, qos, raw=raw)
        return self.subs[topic]

    def publisher(self, topic: str, msg_type, qos):
        if topic not in self.pubs:
            self.pubs[topic] = self.node.create_publisher(msg_type, topic, qos)
        return self.pubs[topic]

    def messages(self, topic: str) -> list:
        with self.lock:
            return [m for _, m in self.records.get(topic, [])]

    def wait_for(self, predicate, timeout: float = 20.0, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.02)
        raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")

    def call(self, srv_type, name: str, request, timeout: float = 60.0):
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f"service {name} not available within {timeout:g} s")
            future = client.call_async(request)
            deadline = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no response from {name} within {timeout:g} s")
                time.sleep(0.01)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self._stop = True
        self._thread.join(2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        if self.context.ok():
            rclpy.shutdown(context=self.context)
