"""The floor of the ROS loop (bench_ros.py's ``floor``): the offline loop's maths alone, through bare rclpy.

A floor plant runs the printhead truth simulation on each Feedforward it takes and publishes the Trial; a
floor learner runs the ILILC update on each Trial and publishes the next Feedforward. Both use the nodes'
QoS and their reader (ilc_topics.thread_reader) and nothing else of them: no validation, divergence guard,
metrics, LearningStatus, per-trial log line or AckWindow. So no layout of rclpy nodes doing the nodes' work
can run faster than this on the same machine. Three layouts:

- ``two``: plant and learner in two processes (as the real nodes run);
- ``one``: both nodes in one process, a thread each (one rclpy context: Fast DDS delivers in process);
- ``all``: as ``one``, with the trial logger's node in that process too (its threads and an executor).

Usage (bench_ros.py starts these): python bench/ros_floor.py learner | plant K READERS | both K READERS |
all K READERS BAG -- ``plant``, ``both`` and ``all`` run K trials once READERS subscribers read the Trial
topic (the learner, plus the trial logger if it runs) and print {"trials_per_second": ...} (all K trials,
first to last publish).
"""

from __future__ import annotations

import json
import sys
import threading
import time

PLANT, LAW, NAMESPACE = "printhead", "ililc", "/printhead"
READERS_WAIT = 60.0  # [s] longest wait for the Trial readers (the learner, the logger)


class FloorLearner:
    """Takes each Trial and publishes the law's next feedforward for it."""

    def __init__(self, node, setup, reference):
        from ilc_topics.qos import FEEDFORWARD_QOS, TRIAL_QOS
        from ilc_topics.thread_reader import ThreadReader

        from ilc_msgs.msg import Feedforward, Trial

        self.node, self._Feedforward, self.sample_time = node, Feedforward, float(setup.sample_time)
        self.law = setup.make_law(LAW, reference)
        self.pub = node.create_publisher(Feedforward, "feedforward", FEEDFORWARD_QOS)
        self.reader = ThreadReader(node)
        self.reader.subscribe(Trial, "trial", TRIAL_QOS)

    def send(self, u, trial: int) -> None:
        from ilc_topics.validation import to_array

        msg = self._Feedforward()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.plant, msg.trial, msg.sample_time, msg.input = PLANT, trial, self.sample_time, to_array(u)
        self.pub.publish(msg)

    def run(self, stopped) -> None:
        from ilc_topics.validation import from_field

        while self.pub.get_subscription_count() < 1 and not stopped():
            time.sleep(0.01)
        time.sleep(0.5)  # matched both ways
        self.send(self.law.initial_input(), 0)
        while not stopped():
            for _, msg, _ in self.reader.take(0.1):
                self.send(self.law.update(from_field(msg.input), from_field(msg.output)), msg.trial + 1)


class FloorPlant:
    """Runs a trial on each Feedforward it takes and publishes the Trial."""

    def __init__(self, node, setup, reference):
        from ilc_topics.qos import FEEDFORWARD_SUB_QOS, TRIAL_QOS
        from ilc_topics.thread_reader import ThreadReader
        from ilc_topics.validation import to_array

        from ilc_msgs.msg import Feedforward, Trial

        self.node, self._Trial, self.sample_time = node, Trial, float(setup.sample_time)
        self.truth = setup.truth(reference, seed=0)
        self.reference = to_array(reference)
        self.pub = node.create_publisher(Trial, "trial", TRIAL_QOS)
        self.reader = ThreadReader(node)
        self.reader.subscribe(Feedforward, "feedforward", FEEDFORWARD_SUB_QOS)

    def run(self, trials: int, readers: int) -> float:
        """Trials/s over ``trials`` trials, once ``readers`` subscribers read the Trial topic."""
        from ilc_topics.validation import from_field, to_array

        deadline = time.monotonic() + READERS_WAIT
        while self.pub.get_subscription_count() < readers:
            if time.monotonic() > deadline:
                raise RuntimeError(f"{self.pub.get_subscription_count()} of {readers} Trial readers after "
                                   f"{READERS_WAIT:g} s")
            time.sleep(0.01)
        stamps = []
        while len(stamps) < trials:
            for _, ff, _ in self.reader.take(1.0):
                result = self.truth.run_trial(from_field(ff.input))
                msg = self._Trial()
                msg.header.stamp = self.node.get_clock().now().to_msg()
                msg.plant, msg.trial, msg.sample_time = PLANT, len(stamps), self.sample_time
                msg.reference, msg.input, msg.output = self.reference, to_array(result.input), to_array(result.output)
                self.pub.publish(msg)
                stamps.append(time.perf_counter())
        return (len(stamps) - 1) / (stamps[-1] - stamps[0])


def main(argv: list[str]) -> None:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from sim_plants.registry import get_setup

    role = argv[0]
    # "all": the trial logger runs in this process too, recording to argv[3]
    rclpy.init(args=["--ros-args", "-p", f"output:={argv[3]}"] if role == "all" else None)
    setup = get_setup(PLANT)
    reference = setup.reference()
    stop = threading.Event()
    if role == "learner":
        learner = FloorLearner(rclpy.create_node("floor_learner", namespace=NAMESPACE), setup, reference)
        try:
            learner.run(stop.is_set)  # until SIGINT
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        return
    trials, readers = int(argv[1]), int(argv[2])
    threads, logger = [], None
    if role in ("both", "all"):
        learner = FloorLearner(rclpy.create_node("floor_learner", namespace=NAMESPACE), setup, reference)
        threads.append(threading.Thread(target=learner.run, args=(stop.is_set,), name="floor_learner"))
    if role == "all":
        from ilc_nodes.trial_logger_node import TrialLoggerNode

        logger, executor = TrialLoggerNode(), SingleThreadedExecutor()  # spins its topic discovery
        executor.add_node(logger)
        threads.append(threading.Thread(target=spin_until, args=(executor, stop), name="floor_logger_executor"))
    for thread in threads:
        thread.start()
    plant = FloorPlant(rclpy.create_node("floor_plant", namespace=NAMESPACE), setup, reference)
    try:
        rate = plant.run(trials, readers)
    finally:
        stop.set()
        for thread in threads:
            thread.join()  # out of their waits before the interpreter ends
        if logger is not None:
            logger.finish()
    print(json.dumps({"trials_per_second": rate}))


def spin_until(executor, stop: threading.Event) -> None:
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)


if __name__ == "__main__":
    main(sys.argv[1:])
