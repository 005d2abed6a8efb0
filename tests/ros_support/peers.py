"""Minimal ROS 2 peers for the interface round-trip test (tests/test_ros_interfaces.py) and the trial
logger's stop (tests/test_logger_answers.py).

Run as separate processes: `python peers.py MODE ...`. They exercise the built ilc_msgs over
real rclpy + Fast DDS; they are test fixtures, not part of the node suite.

modes:
  answerer            subscribes `trial`, answers each Trial k with Feedforward k+1 whose
                      input is Trial.input + (reference - output)
  asker K N           publishes K Trials of N samples once the answerer is matched, prints one
                      JSON line per Feedforward received, exits after K answers
  pulse-server        serves `design_pulse` with a placeholder answer (waveform = 2*reference)
  pulse-client N      calls `design_pulse` once with an N-sample reference, prints the response
  late-status         publishes Trial 0 on `trial` once `trial` and `learning_status` have a subscriber
                      each (with the suite's QoS), prints "trial 0 published", and publishes its
                      LearningStatus 0 when a line arrives on stdin
"""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ilc_msgs.msg import Feedforward, LearningStatus, Trial
from ilc_msgs.srv import DesignPulse

TRIAL_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
FF_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def answerer():
    node = Node("answerer")
    pub = node.create_publisher(Feedforward, "feedforward", FF_QOS)

    def on_trial(msg: Trial):
        ff = Feedforward(plant=msg.plant, trial=msg.trial + 1, law="echo", sample_time=msg.sample_time)
        ff.input = [u + r - y for u, r, y in zip(msg.input, msg.reference, msg.output)]
        pub.publish(ff)

    node.create_subscription(Trial, "trial", on_trial, TRIAL_QOS)
    rclpy.spin(node)


def asker(k: int, n: int):
    node = Node("asker")
    pub = node.create_publisher(Trial, "trial", TRIAL_QOS)
    answers = []
    node.create_subscription(Feedforward, "feedforward", answers.append, FF_QOS)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    for j in range(k):
        msg = Trial(plant="peer", trial=j, sample_time=1e-3, feedforward_trial=j - 1, stale=False)
        msg.reference = [float(i) for i in range(n)]
        msg.input = [0.5 * j] * n
        msg.output = [float(i) - 1.0 for i in range(n)]
        pub.publish(msg)
        while len(answers) <= j and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        ff = answers[j]
        print(json.dumps({"trial": ff.trial, "plant": ff.plant, "law": ff.law, "n": len(ff.input),
                          "input": list(ff.input)}), flush=True)


def late_status():
    from ilc_topics import qos

    node = Node("late_status")
    trials = node.create_publisher(Trial, "trial", qos.TRIAL_QOS)
    statuses = node.create_publisher(LearningStatus, "learning_status", qos.STATUS_WRITER_QOS)
    deadline = time.monotonic() + 30
    while min(trials.get_subscription_count(), statuses.get_subscription_count()) == 0:
        if time.monotonic() > deadline:
            raise SystemExit("no subscriber on trial and learning_status")
        rclpy.spin_once(node, timeout_sec=0.05)
    trials.publish(Trial(plant="peer", trial=0, sample_time=1e-3, feedforward_trial=-1, reference=[1.0],
                         input=[0.0], output=[0.5]))
    print("trial 0 published", flush=True)
    sys.stdin.readline()
    statuses.publish(LearningStatus(plant="peer", trial=0, law="peer"))
    print("status 0 published", flush=True)
    rclpy.spin(node)


def pulse_server():
    node = Node("pulse_peer")

    def serve(req, resp):
        resp.success = True
        resp.message = f"placeholder for method {req.method}"
        resp.waveform = [2.0 * r for r in req.reference]
        resp.sample_time = req.sample_time
        resp.vertex_costs = [float(v) for v in range(req.vertex_count)]
        return resp

    node.create_service(DesignPulse, "design_pulse", serve)
    rclpy.spin(node)


def pulse_client(n: int):
    node = Node("pulse_client_peer")
    client = node.create_client(DesignPulse, "design_pulse")
    if not client.wait_for_service(timeout_sec=30):
        raise SystemExit("design_pulse did not appear")
    req = DesignPulse.Request(method="robust-pdlf", sample_time=0.25e-6, vertex_count=4)
    req.reference = [0.1 * i for i in range(n)]
    future = client.call_async(req)
    rclpy.spin_until_future_complete(node, future, timeout_sec=30)
    resp = future.result()
    print(json.dumps({"success": resp.success, "message": resp.message, "waveform": list(resp.waveform),
                      "sample_time": resp.sample_time, "vertex_costs": list(resp.vertex_costs)}), flush=True)


if __name__ == "__main__":
    from rclpy.utilities import remove_ros_args

    rclpy.init()
    argv = remove_ros_args(sys.argv)
    mode, args = argv[1], [int(a) for a in argv[2:]]
    try:
        {"answerer": answerer, "asker": asker, "pulse-server": pulse_server, "pulse-client": pulse_client,
         "late-status": late_status}[mode](*args)
    except KeyboardInterrupt:
        pass
    finally:
        if rclpy.ok():
            rclpy.shutdown()
