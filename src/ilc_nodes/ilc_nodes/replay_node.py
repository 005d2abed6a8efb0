"""Replay node: republishes a trial log's raw CDR messages on their recorded topics.

Parameters (SPECS; ilc_topics.parameters: wrong types, ranges and unknown names are one-line
errors): bag (directory or .mcap, required), wait_for_subscribers (start once every Trial topic has
that many subscribers, at most 30 s; default 0), rate (speed factor of the recorded timing; 0 = as
fast as possible), step (publish one trial at a time: the next one on Enter or on a ~/step
std_srvs/Trigger call), prefix (namespace prepended to every topic, '' = the recorded ones).
The node exits when the log is exhausted.
"""

from __future__ import annotations

import sys
import threading
import time

import rclpy
import rclpy.duration
from ilc_topics.node_main import run_node
from ilc_topics.parameters import Param, ParameterError, declare
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from ilc_nodes.bag import read_bag
from ilc_nodes.trial_logger_node import subscription_qos

SPECS = [
    Param("bag", "", "bag directory or .mcap file to replay (required)"),
    Param("rate", 1.0, "speed factor of the recorded timing; 0 = as fast as possible", minimum=0.0),
    Param("step", False, "one trial at a time: the next on Enter or a ~/step call"),
    Param("prefix", "", "namespace prepended to every recorded topic; '' = the recorded ones"),
    Param("wait_for_subscribers", 0, "start once every Trial topic has this many subscribers (at most 30 s)",
          minimum=0),
]


class ReplayNode(Node):
    def __init__(self):
        super().__init__("replay")
        from std_srvs.srv import Trigger

        import ilc_msgs.msg

        v = declare(self, SPECS)
        self.path, self.rate, self.step = v["bag"], v["rate"], v["step"]
        prefix = v["prefix"].rstrip("/")
        self.wait_subscribers = v["wait_for_subscribers"]
        if not self.path:
            raise ParameterError("parameter bag: a bag directory or .mcap file is required")
        self.log = read_bag(self.path)
        self.pubs = {}
        for topic, (msgtype, _) in self.log.topics.items():
            cls = getattr(ilc_msgs.msg, msgtype.rsplit("/", 1)[1])
            self.pubs[topic] = self.create_publisher(cls, prefix + topic, subscription_qos(msgtype))
        self._go = threading.Semaphore(0)
        self.create_service(Trigger, "~/step", self._on_step)
        self.done = threading.Event()
        self.get_logger().info(f"replaying {len(self.log.messages)} messages from {self.path}"
                               + (" step by step" if self.step else f" at rate {self.rate:g}"))

    def _on_step(self, request, response):
        self._go.release()
        response.success = True
        response.message = "next trial"
        return response

    def _stdin(self):
        for _ in sys.stdin:
            self._go.release()

    def play(self):
        if self.step and sys.stdin and sys.stdin.isatty():
            threading.Thread(target=self._stdin, daemon=True).start()
        deadline = time.monotonic() + 30.0
        trial_pubs = [self.pubs[t] for t, (mt, _) in self.log.topics.items() if mt == "ilc_msgs/msg/Trial"]
        while self.wait_subscribers and time.monotonic() < deadline and rclpy.ok() and \
                not all(p.get_subscription_count() >= self.wait_subscribers for p in trial_pubs):
            time.sleep(0.05)
        time.sleep(1.0)  # let other subscribers match
        t0_log = self.log.messages[0].log_time if self.log.messages else 0
        t0 = time.monotonic()
        for m in self.log.messages:
            if not rclpy.ok():
                break
            if self.step and m.msgtype == "ilc_msgs/msg/Trial":
                print("replay: press Enter (or call ~/step) for the next trial", file=sys.stderr, flush=True)
                while not self._go.acquire(timeout=0.2):
                    if not rclpy.ok():
                        return
            elif not self.step and self.rate > 0:
                delay = (m.log_time - t0_log) / 1e9 / self.rate - (time.monotonic() - t0)
                if delay > 0:
                    time.sleep(delay)
            self.pubs[m.topic].publish(m.data)
        for pub in self.pubs.values():  # reliable: let matched subscribers receive everything
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
        time.sleep(0.2)
        self.get_logger().info("replay finished")
        self.done.set()


def _spin(node: ReplayNode) -> None:
    player = threading.Thread(target=node.play, daemon=True)
    player.start()
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    while rclpy.ok() and not node.done.is_set():
        executor.spin_once(timeout_sec=0.1)


def main(args=None):
    sys.exit(run_node("replay", ReplayNode, _spin, args=args))


if __name__ == "__main__":
    main()
