"""Generic plant node: runs trial after trial of a truth simulation and publishes each Trial.

Trial k runs with the Feedforward for k; if it does not arrive within ``feedforward_timeout``
the newest valid input for a trial not after k is applied and the trial is marked stale (before
any arrives: the plant's initial input, zeros or the start-up pulse, feedforward_trial = -1).
Feedforward that does not fit the plant (wrong plant name / length / sample time, non-finite
samples, a trial index more than ``max_trial_lead`` ahead, sim_plants.nodes.inputs) is
rejected with a logged reason and never applied. More than one publisher of ``feedforward`` is
warned about, naming them (once, and again when the set changes).

Start trial (``start_trial``, issue 13 item 7): -1 (default) resynchronises with the learner:
once ``trial`` has ``wait_for_subscribers`` subscribers the node waits (at most
``feedforward_timeout``) for the learner's latest Feedforward (transient-local) and starts at
its trial index; without a publisher of ``feedforward`` it starts at 0 after 0.5 s. Publishers
announcing different indices are a start-up error. An explicit index >= 0 starts there.

After ``n_trials`` trials the node stays up by default (its transient-local Trial history still
serves a restarted learner or a late logger, and ``ilc demo`` stops its graph itself); with
``exit_when_done`` it exits with status 0 once every subscriber acknowledged the trials.
A Trial is never published over one some subscriber has not acknowledged yet (keep-last 10; at most
``feedforward_timeout`` of waiting, ilc_topics.qos.AckWindow), so a slow or late-matched logger loses
none; a stop (SIGINT/SIGTERM) ends the trial thread and then waits (at most 5 s; a second signal cuts it
short) until every subscriber acknowledged the trials published (ilc_topics.qos.deliver). A failing
truth simulation (an exception or a non-finite output) ends the node with an ERROR line and exit
status 1. Parameters: sim_plants.nodes.plant_params (docs/nodes.md).

Start-up pulse (inkjet_channel, pulse_method set): at start-up the node asks the design_pulse
service for a pulse of that method for its channel (voltage_limit = its input limit), zero-pads
it to the trial length and runs trial 0 on it at once (feedforward_trial -1, not stale); a
learner's Feedforward for trial 0 (its initial input) is not applied, so the learner learns
from the designed pulse. Without a learner every later trial reuses it (stale).
"""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
import rclpy
from ilc_topics.node_main import STARTUP_ERRORS, StopRequests, run_node
from ilc_topics.parameters import ParameterError, declare
from ilc_topics.qos import FEEDFORWARD_SUB_QOS, FEEDFORWARD_TOPIC, TRIAL_QOS, AckWindow, deliver
from ilc_topics.thread_reader import ThreadReader
from ilc_topics.validation import feedforward_problem, from_field, to_array
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from sim_plants.nodes.inputs import TrialInputs
from sim_plants.nodes.plant_params import check_pulse, input_limits, plant_specs
from sim_plants.registry import get_setup

RESYNC_SETTLE = 0.1  # [s] no new Feedforward for this long: the history burst is complete
NO_PUBLISHER_WAIT = 0.5  # [s] resynchronisation gives up this early when nobody publishes feedforward
PUBLISHER_CHECK_PERIOD = 1.0  # [s] how often the publishers of feedforward are counted


class SimulationError(RuntimeError):
    """The truth simulation failed in the trial loop (it ends the node, exit status 1)."""


class PlantNode(Node):
    """``thread_reader``: the trial thread takes the Feedforward itself (ilc_topics.thread_reader; the node
    runs alone in its process); otherwise the executor's callback hands it over (a fleet host)."""

    def __init__(self, default_plant: str = "lag", node_name: str = "plant", axis: str | None = None,
                 thread_reader: bool = False):
        super().__init__(node_name)
        from ilc_msgs.msg import Feedforward, Trial

        self._Trial = Trial
        v = declare(self, plant_specs(default_plant, axis, inkjet=default_plant == "inkjet"))
        plant = v["plant"] if axis is None else f"{v['plant']}-{v['axis']}"
        self.seed = v["seed"]
        self.n_trials, self.exit_when_done = v["n_trials"], v["exit_when_done"]
        self.start_trial = v["start_trial"]
        self.timeout, self.period = v["feedforward_timeout"], v["trial_period"]
        self.wait_subscribers = v["wait_for_subscribers"]
        self.pulse_method = v.get("pulse_method", "")
        self.pulse_preset, self.pulse_length = v.get("pulse_preset"), v.get("pulse_length")
        self.pulse_service, self.pulse_timeout = v.get("pulse_service"), v.get("pulse_timeout")

        if v["model_file"]:
            from sim_plants.described.setup import DescribedSetup

            self.setup = DescribedSetup(v["model_file"])
            plant = self.setup.name
        else:
            self.setup = get_setup(plant)
        self.plant = plant
        self.reference = self.setup.reference(v["reference_file"] or None)
        model_error = None if math.isnan(v["model_error"]) else v["model_error"]
        self.truth = self.setup.truth(self.reference, seed=self.seed, model_error=model_error)
        self.truth.input_limits = input_limits(v, self.truth.input_limits)
        self.n = self.reference.size
        check_pulse(v, self.n)
        self.sample_time = float(self.truth.sample_time)
        self._reference_field = to_array(self.reference)

        self._cond = threading.Condition()
        self._inputs = TrialInputs(np.zeros(self.n), v["max_trial_lead"])
        self._announced: list[int] = []  # trial indices of the valid Feedforward received before the start
        self._running = True
        self.finished = threading.Event()
        self.failure = ""
        self.trials_done = 0
        self.rejected = 0
        self.startup_pulse: np.ndarray | None = None  # trial 0's input when pulse_method is set
        self._ff_publishers: list[str] = []
        self.worker: threading.Thread | None = None  # the trial thread (run; a fleet host keeps its own)

        self.pub = self.create_publisher(Trial, "trial", TRIAL_QOS)
        self._acks = AckWindow(self.pub, TRIAL_QOS.depth, self.timeout, self.get_logger())
        if thread_reader:
            self._reader = ThreadReader(self)
            self._reader.subscribe(Feedforward, FEEDFORWARD_TOPIC, FEEDFORWARD_SUB_QOS)
        else:
            self._reader = None
            self.create_subscription(Feedforward, FEEDFORWARD_TOPIC, self._on_feedforward, FEEDFORWARD_SUB_QOS)
        self._ff_topic = self.resolve_topic_name(FEEDFORWARD_TOPIC)
        self.create_timer(PUBLISHER_CHECK_PERIOD, self._check_publishers)
        self.get_logger().info(
            f"plant {plant}: N={self.n}, T={self.sample_time:g} s, seed {self.seed}, "
            f"input limits {self.truth.input_limits}, n_trials {self.n_trials or 'unlimited'}")

    # --- start-up pulse (inkjet channel) ----------------------------------------------------
    def fetch_pulse(self) -> None:
        """Take the initial input from the design_pulse service (pulse_method parameter)."""
        if not self.pulse_method:
            return
        from ilc_msgs.srv import DesignPulse

        client = self.create_client(DesignPulse, self.pulse_service)
        if not client.wait_for_service(timeout_sec=self.pulse_timeout):
            raise RuntimeError(f"service {self.pulse_service!r} not available within {self.pulse_timeout:g} s")
        req = DesignPulse.Request()
        req.method, req.plant_preset, req.pulse_length = self.pulse_method, self.pulse_preset, self.pulse_length
        limit = min(abs(x) for x in self.truth.input_limits)
        req.voltage_limit = limit if math.isfinite(limit) else 0.0
        future = client.call_async(req)
        deadline = time.monotonic() + self.pulse_timeout
        while not future.done() and time.monotonic() < deadline:  # short waits: a stop request interrupts
            rclpy.spin_once(self, timeout_sec=StopRequests.PERIOD)
        resp = future.result()
        if resp is None or not resp.success:
            raise RuntimeError(f"design_pulse failed: {getattr(resp, 'message', 'no response')}")
        pulse = from_field(resp.waveform)
        if pulse.size > self.n:
            raise RuntimeError(f"pulse from design_pulse has {pulse.size} samples, the trial only {self.n}")
        u = np.concatenate([pulse, np.zeros(self.n - pulse.size)])  # the pulse, then rest
        problem = feedforward_problem(self.plant, self.n, self.plant, u, resp.sample_time, self.sample_time)
        if problem:
            raise RuntimeError(f"pulse from design_pulse unusable: {problem}")
        with self._cond:
            self._inputs.fallback = (-1, u)
            self._inputs.discard(0)  # a learner's input for trial 0 that came before the pulse
            self.startup_pulse = u
        self.get_logger().info(f"start-up pulse from {self.pulse_service} ({self.pulse_method}): "
                               f"{pulse.size} samples (zero-padded to {self.n}), max |u| {np.max(np.abs(u)):.4g} V")

    # --- callbacks: wiring only ---------------------------------------------------------------
    def _on_feedforward(self, msg) -> None:
        k = int(msg.trial)
        u = from_field(msg.input)
        problem = feedforward_problem(self.plant, self.n, msg.plant, u, msg.sample_time, self.sample_time)
        with self._cond:
            if not problem and self._inputs.current is None:
                self._announced.append(k)
            if not problem and k == 0 and self.startup_pulse is not None:
                self.get_logger().info("feedforward for trial 0 not applied: trial 0 runs the start-up pulse")
                return
            problem = problem or self._inputs.offer(k, u)
            self._cond.notify_all()
        if problem:
            self._reject(f"rejected feedforward for trial {k}: {problem}")

    def _reject(self, reason: str) -> None:
        self.rejected += 1
        self.get_logger().error(reason)  # the one ERROR call site of a refused Feedforward

    def _check_publishers(self) -> None:
        """Warn when more than one node publishes feedforward (once per set of publishers)."""
        names = self._publisher_names()
        if len(names) > 1 and names != self._ff_publishers:
            self.get_logger().warning(
                f"{len(names)} publishers of {self._ff_topic}: {', '.join(names)}; one learner must drive "
                "this plant (a second learner in this namespace, or a foreign source?)")
        self._ff_publishers = names if len(names) > 1 else []

    # --- the trial loop (worker thread) -------------------------------------------------------
    def stop(self) -> None:
        with self._cond:
            self._running = False
            self._cond.notify_all()

    def loop(self) -> None:
        """The worker thread: trials until n_trials, a stop or a simulation failure."""
        try:
            self._loop()
        except (SimulationError, ParameterError) as exc:
            self._fail(str(exc))
        except Exception as exc:  # noqa: BLE001 - a simulation error ends the node, never a silent dead thread
            if self._running and self.context.ok():
                self._fail(f"trial loop stopped: {type(exc).__name__}: {exc}")
            # else: a normal stop (SIGINT/SIGTERM) shut the context down under a publish: nothing to report
        finally:
            self.finished.set()  # the main thread sees it within one spin (0.2 s)

    def _fail(self, reason: str) -> None:
        self.failure = reason
        self.get_logger().error(reason)

    def _loop(self) -> None:
        while self._running and self.pub.get_subscription_count() < self.wait_subscribers:
            self._receive(lambda: False, 0.02)  # Feedforward that comes meanwhile is judged (and logged) at once
        if not self._running:
            return
        k = self._first_trial()
        last = None if self.n_trials == 0 else k + self.n_trials
        while self._running and (last is None or k < last):
            t0 = time.monotonic()
            u, ff_trial, stale = self._feedforward_for(k)
            if not self._running:
                return
            self._publish(k, u, ff_trial, stale)
            k += 1
            self.trials_done += 1
            rest = self.period - (time.monotonic() - t0)
            if rest > 0:
                with self._cond:
                    self._cond.wait_for(lambda: not self._running, timeout=rest)
        if self._running:
            self._done()
        while self._running and not self.exit_when_done and self._reader is not None:  # staying up: a
            self._receive(lambda: False, StopRequests.PERIOD)  # Feedforward is still judged, QoS events run

    def _first_trial(self) -> int:
        """The index of the first trial: start_trial, or the learner's latest Feedforward (item 7)."""
        if self.start_trial >= 0:
            k, how = self.start_trial, "start_trial"
        else:
            k, how = self._resync()
        with self._cond:
            refused = self._inputs.begin(k)
        for reason in refused:
            self._reject(reason)
        self.get_logger().info(f"plant {self.plant}: first trial {k} ({how})")
        return k

    def _resync(self) -> tuple[int, str]:
        """The learner's next trial: the highest index of the recent Feedforward history (transient-local,
        delivered as a burst to a restarted plant), once no more arrive for RESYNC_SETTLE."""
        t0 = time.monotonic()
        deadline, give_up = t0 + self.timeout, t0 + NO_PUBLISHER_WAIT
        seen, quiet_since = 0, time.monotonic()
        while self._running:
            publishers = self.count_publishers(self._ff_topic)
            now = time.monotonic()
            with self._cond:
                count = len(self._announced)
            if count != seen:
                seen, quiet_since = count, now
            settled = seen and now - quiet_since >= RESYNC_SETTLE
            if settled or now >= deadline or (not publishers and now >= give_up):
                break
            self._receive(lambda n=seen: len(self._announced) != n, 0.02)
        with self._cond:
            announced = sorted(set(self._announced))
        waited = f"after {time.monotonic() - t0:.2f} s"
        if not announced:
            return 0, f"no Feedforward to resynchronise from {waited}"
        if len(announced) > 1 and self.count_publishers(self._ff_topic) > 1:
            raise ParameterError(
                f"cannot resynchronise: the publishers of {self._ff_topic} ({', '.join(self._publisher_names())}) "
                f"announce trials {', '.join(map(str, announced))}; stop the foreign publisher or set start_trial")
        return announced[-1], f"resynchronised with the latest Feedforward {waited}"

    def _publisher_names(self) -> list[str]:
        return sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                      for i in self.get_publishers_info_by_topic(self._ff_topic))

    def _feedforward_for(self, k: int):
        if k == 0 and self.startup_pulse is not None:
            return self.startup_pulse, -1, False
        with self._cond:
            refused = self._inputs.begin(k)
        for reason in refused:
            self._reject(reason)
        self._receive(lambda: self._inputs.has(k), self.timeout)
        with self._cond:
            return self._inputs.take(k)

    def _receive(self, ready, timeout: float) -> None:
        """Let Feedforward arrive until ``ready()`` (evaluated under the lock), a stop, or ``timeout`` [s]."""
        if self._reader is None:  # the executor's callback offers it
            with self._cond:
                self._cond.wait_for(lambda: ready() or not self._running, timeout=timeout)
            return
        deadline = time.monotonic() + timeout
        while self._running:
            with self._cond:
                if ready():
                    return
            rest = deadline - time.monotonic()
            if rest <= 0:
                return
            for _, msg, _ in self._reader.take(min(rest, StopRequests.PERIOD)):
                self._on_feedforward(msg)

    def _publish(self, k: int, u: np.ndarray, ff_trial: int, stale: bool) -> None:
        result = self.truth.run_trial(u)
        bad = np.flatnonzero(~np.isfinite(result.output))
        if bad.size:
            raise SimulationError(f"trial {k}: the truth simulation of {self.plant} gave {bad.size} non-finite "
                                  f"output sample(s), first at k={bad[0]} (model_error too large?)")
        msg = self._Trial()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.plant = self.plant
        msg.trial = k
        msg.sample_time = self.sample_time
        msg.feedforward_trial = ff_trial
        msg.stale = stale
        msg.reference = self._reference_field
        msg.input = to_array(result.input)
        msg.output = to_array(result.output)
        self._acks.wait(f"trial {k}", lambda: self._running)  # never overwrite an unacknowledged Trial
        self.pub.publish(msg)
        if stale:
            self.get_logger().warning(f"trial {k}: no feedforward for it within {self.timeout:g} s; "
                                      f"applied the one for trial {ff_trial} (stale)")
        if result.saturated_samples:
            self.get_logger().warning(f"trial {k}: {result.saturated_samples} input sample(s) saturated")

    def _done(self) -> None:
        if not self.exit_when_done:
            self.get_logger().info(f"plant {self.plant}: {self.trials_done} trials done; staying up (its Trial "
                                   "history serves a late learner or logger, a Feedforward is still judged; "
                                   "exit_when_done:=true exits)")
            return
        missing = deliver([self.pub], self.timeout)
        self.get_logger().info(f"plant {self.plant}: {self.trials_done} trials done; exiting"
                               + (f" (not every subscriber acknowledged within {self.timeout:g} s)" if missing else ""))

    def published(self) -> list:
        """The publishers whose samples a clean stop delivers (StopRequests.deliver)."""
        return [self.pub]


def _spin(node: PlantNode, stop: StopRequests) -> int:
    """The start-up pulse, then the trial thread until stopped, done (exit_when_done) or failed; the exit status."""
    node.fetch_pulse()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.worker = stop.start_worker(node.loop, "trials")
    stop.spin(executor, lambda: node.finished.is_set() and (node.failure or node.exit_when_done))
    return 1 if node.failure else 0


def _stop(node: PlantNode, stop: StopRequests) -> None:
    node.stop()
    if node.worker is not None:
        node.worker.join(5.0)
        stop.deliver([node])


def run(default_plant: str = "lag", node_name: str = "plant", axis: str | None = None, args=None) -> int:
    """Run one plant node until stopped, done (exit_when_done) or failed; the exit status."""
    stop = StopRequests()
    return run_node(node_name, lambda: PlantNode(default_plant, node_name, axis, thread_reader=True),
                    lambda node: _spin(node, stop),
                    finish=lambda node: _stop(node, stop), args=args, errors=(*STARTUP_ERRORS, RuntimeError), stop=stop)


def main(args=None):
    sys.exit(run("lag", "plant", args=args))


def printhead_main(args=None):
    sys.exit(run("printhead", "printhead", args=args))


def ejet_main(args=None):
    sys.exit(run("ejet", "ejet", args=args))


def murd_main(args=None):
    sys.exit(run("murd", "murd", axis="x", args=args))


def inkjet_channel_main(args=None):
    sys.exit(run("inkjet", "inkjet_channel", args=args))


if __name__ == "__main__":
    main()
