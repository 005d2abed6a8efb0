"""A stand-in for a vendor's machine driver (tests/test_device_contract.py): it knows the ilc-ros
topic contract of docs/your_machine.md and nothing else of the suite (rclpy, ilc_msgs, numpy, scipy
only: no sim_plants, no ilc_core, no ilc_topics).

It runs its own LTI truth, G(s) = num(s)/den(s) sampled with a zero-order hold, trial after trial:
trial k applies the Feedforward for k (or, after a timeout, the latest one, marked stale), publishes
the Trial at its end and prints one JSON line {trial, nrmse, stale, feedforward_trial}.

usage: vendor_driver.py --plant NAME --reference REF.csv --sample-time T --num ... --den ... --trials K
       [--ros-args -r __ns:=/NAME]
"""

import argparse
import json
import sys
import threading

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy.signal import cont2discrete, lfilter

from ilc_msgs.msg import Feedforward, Trial

# The QoS of docs/your_machine.md, "Topics and QoS".
TRIAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
FEEDFORWARD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Driver(Node):
    def __init__(self, args):
        super().__init__("vendor_driver")
        self.plant, self.T = args.plant, args.sample_time
        self.reference = np.loadtxt(args.reference, delimiter=",", comments="#", ndmin=2)[:, -1]
        num, den, _ = cont2discrete((args.num, args.den), self.T, method="zoh")
        self.num, self.den = np.ravel(num), np.ravel(den)
        self.noise, self.rng = args.noise, np.random.default_rng(1)
        self.limits = args.limits
        self.inputs: dict[int, np.ndarray] = {}
        self.cond = threading.Condition()
        self.pub = self.create_publisher(Trial, "trial", TRIAL_QOS)
        self.create_subscription(Feedforward, "feedforward", self.on_feedforward, FEEDFORWARD_QOS)

    def on_feedforward(self, msg):
        u = np.asarray(msg.input, dtype=float)
        if msg.plant != self.plant or u.size != self.reference.size or not np.all(np.isfinite(u)):
            return  # a real driver logs and ignores input that does not fit
        with self.cond:
            self.inputs[int(msg.trial)] = u
            self.cond.notify_all()

    def input_for(self, k, timeout):
        with self.cond:
            self.cond.wait_for(lambda: k in self.inputs, timeout=timeout)
            if k in self.inputs:
                return self.inputs[k], k, False
            latest = max(self.inputs, default=-1)
            return self.inputs.get(latest, np.zeros(self.reference.size)), latest, True

    def run_trial(self, k, timeout):
        u, ff_trial, stale = self.input_for(k, timeout)
        u = np.clip(u, *self.limits)
        y = lfilter(self.num, self.den, u) + self.noise * self.rng.standard_normal(u.size)
        msg = Trial(plant=self.plant, trial=k, sample_time=self.T, feedforward_trial=ff_trial, stale=stale)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.reference, msg.input, msg.output = self.reference.tolist(), u.tolist(), y.tolist()
        self.pub.publish(msg)
        e = self.reference - y
        nrmse = float(np.sqrt(np.mean(e ** 2)) / np.max(np.abs(self.reference)))
        print(json.dumps({"trial": k, "nrmse": nrmse, "stale": stale, "feedforward_trial": ff_trial}), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--plant", required=True)
    ap.add_argument("--reference", required=True)
    ap.add_argument("--sample-time", type=float, required=True)
    ap.add_argument("--num", type=float, nargs="+", required=True)
    ap.add_argument("--den", type=float, nargs="+", required=True)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--limits", type=float, nargs=2, default=(-np.inf, np.inf))
    ap.add_argument("--timeout", type=float, default=15.0)
    ap.add_argument("--subscribers", type=int, default=2, help="start once `trial` has this many subscribers")
    args, _ = ap.parse_known_args(rclpy.utilities.remove_ros_args(sys.argv)[1:])
    rclpy.init(args=sys.argv)
    node = Driver(args)
    spinner = threading.Thread(target=rclpy.spin, args=(node,), daemon=True)
    spinner.start()
    try:
        while node.pub.get_subscription_count() < args.subscribers:
            threading.Event().wait(0.05)
        for k in range(args.trials):
            node.run_trial(k, args.timeout)
        threading.Event().wait(1.0)  # let the last Trial reach the logger before leaving the graph
    finally:
        rclpy.shutdown()
        spinner.join(5)


if __name__ == "__main__":
    main()
