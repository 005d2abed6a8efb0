"""Generic plant node: runs trial after trial of a truth simulation and publishes each Trial.

Trial k runs with the Feedforward for k; if it does not arrive within ``feedforward_timeout``
the latest valid one is applied and the trial is marked stale (before any arrives: the
plant's initial input, zeros or the start-up pulse, feedforward_trial = -1). Feedforward that
does not fit the plant (wrong plant name / length / sample time, non-finite samples) is
rejected with a logged reason and never applied.

Parameters: plant (a built-in plant) or model_file (a plant description file: its truth block is
simulated, docs/your_machine.md), seed, model_error (NaN = the plant's documented value), reference_file,
n_trials (0 = until stopped), feedforward_timeout [s], trial_period [s] (0 = as fast as
feedforward arrives), wait_for_subscribers (start trial 0 once `trial` has that many
subscribers), input_min / input_max (NaN = the plant's limits); the murd main adds axis
(x|y|z -> plant murd-<axis>); inkjet_channel adds pulse_method ('' = none), pulse_preset,
pulse_length (0 = the method's default), pulse_service, pulse_timeout [s].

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
from ilc_topics.qos import FEEDFORWARD_SUB_QOS, TRIAL_QOS
from ilc_topics.validation import feedforward_problem, from_field, to_array
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from sim_plants.registry import get_setup


class PlantNode(Node):
    def __init__(self, default_plant: str = "lag", node_name: str = "plant", axis: str | None = None):
        super().__init__(node_name)
        from ilc_msgs.msg import Feedforward, Trial

        self._Trial = Trial
        p = self.declare_parameter
        plant = p("plant", default_plant).value
        if axis is not None:
            axis = p("axis", axis).value
            if axis not in ("x", "y", "z"):
                raise ValueError(f"axis must be x, y or z, got {axis!r}")
            plant = f"{plant}-{axis}"
        model_file = p("model_file", "").value
        self.seed = int(p("seed", 0).value)
        model_error = float(p("model_error", math.nan).value)
        reference_file = p("reference_file", "").value
        self.n_trials = int(p("n_trials", 0).value)
        self.timeout = float(p("feedforward_timeout", 1.0).value)
        self.period = float(p("trial_period", 0.0).value)
        self.wait_subscribers = int(p("wait_for_subscribers", 1).value)
        input_min = float(p("input_min", math.nan).value)
        input_max = float(p("input_max", math.nan).value)
        self.pulse_method = p("pulse_method", "").value if default_plant == "inkjet" else ""
        if default_plant == "inkjet":
            self.pulse_preset = p("pulse_preset", "khalate2012").value
            self.pulse_length = int(p("pulse_length", 0).value)
            self.pulse_service = p("pulse_service", "/design_pulse").value
            self.pulse_timeout = float(p("pulse_timeout", 120.0).value)

        if model_file:
            from sim_plants.described.setup import DescribedSetup

            self.setup = DescribedSetup(model_file)
        else:
            self.setup = get_setup(plant)
        plant = self.setup.name if model_file else plant
        self.plant = plant
        self.reference = self.setup.reference(reference_file or None)
        self.truth = self.setup.truth(self.reference, seed=self.seed,
                                      model_error=None if math.isnan(model_error) else model_error)
        lo, hi = self.truth.input_limits
        self.truth.input_limits = (lo if math.isnan(input_min) else input_min,
                                   hi if math.isnan(input_max) else input_max)
        self.n = self.reference.size
        self.sample_time = float(self.truth.sample_time)
        self._reference_field = to_array(self.reference)

        self._cond = threading.Condition()
        self._ffs: dict[int, np.ndarray] = {}
        self._latest: tuple[int, np.ndarray] = (-1, np.zeros(self.n))
        self._running = True
        self.trials_done = 0
        self.rejected = 0
        self.startup_pulse: np.ndarray | None = None  # trial 0's input when pulse_method is set

        self.pub = self.create_publisher(Trial, "trial", TRIAL_QOS)
        self.create_subscription(Feedforward, "feedforward", self._on_feedforward, FEEDFORWARD_SUB_QOS)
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
        rclpy.spin_until_future_complete(self, future, timeout_sec=self.pulse_timeout)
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
        self._latest = (-1, u)
        self.startup_pulse = u
        self.get_logger().info(f"start-up pulse from {self.pulse_service} ({self.pulse_method}): "
                               f"{pulse.size} samples (zero-padded to {self.n}), max |u| {np.max(np.abs(u)):.4g} V")

    # --- callbacks: wiring only ---------------------------------------------------------------
    def _on_feedforward(self, msg) -> None:
        u = from_field(msg.input)
        problem = feedforward_problem(self.plant, self.n, msg.plant, u, msg.sample_time, self.sample_time)
        if problem:
            self.rejected += 1
            self.get_logger().error(f"rejected feedforward for trial {msg.trial}: {problem}")
            return
        k = int(msg.trial)
        if k == 0 and self.startup_pulse is not None:
            self.get_logger().info("feedforward for trial 0 not applied: trial 0 runs the start-up pulse")
            return
        with self._cond:
            self._ffs[k] = u
            for old in [j for j in self._ffs if j < k - 20]:
                del self._ffs[old]
            if k >= self._latest[0]:
                self._latest = (k, u)
            self._cond.notify_all()

    # --- the trial loop (worker thread) -------------------------------------------------------
    def stop(self) -> None:
        with self._cond:
            self._running = False
            self._cond.notify_all()

    def _feedforward_for(self, k: int):
        if k == 0 and self.startup_pulse is not None:
            return self.startup_pulse, -1, False
        with self._cond:
            self._cond.wait_for(lambda: k in self._ffs or not self._running, timeout=self.timeout)
            if k in self._ffs:
                return self._ffs[k], k, False
            j, u = self._latest
            return u, j, True

    def loop(self) -> None:
        try:
            self._loop()
        except Exception as exc:  # a simulation error must be visible, not a silent dead thread
            self.get_logger().fatal(f"trial loop stopped: {exc!r}")
            raise

    def _loop(self) -> None:
        while self._running and self.pub.get_subscription_count() < self.wait_subscribers:
            time.sleep(0.02)
        k = 0
        while self._running and (self.n_trials == 0 or k < self.n_trials):
            t0 = time.monotonic()
            u, ff_trial, stale = self._feedforward_for(k)
            if not self._running:
                break
            result = self.truth.run_trial(u)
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
            self.pub.publish(msg)
            if stale:
                self.get_logger().warning(f"trial {k}: no feedforward for it within {self.timeout:g} s; "
                                          f"applied the one for trial {ff_trial} (stale)")
            if result.saturated_samples:
                self.get_logger().warning(f"trial {k}: {result.saturated_samples} input sample(s) saturated")
            k += 1
            self.trials_done = k
            rest = self.period - (time.monotonic() - t0)
            if rest > 0:
                with self._cond:
                    self._cond.wait_for(lambda: not self._running, timeout=rest)
        if self._running:
            self.get_logger().info(f"plant {self.plant}: {k} trials done")


def run(default_plant: str = "lag", node_name: str = "plant", axis: str | None = None, args=None) -> int:
    rclpy.init(args=args)
    node = None
    worker = None
    try:
        node = PlantNode(default_plant, node_name, axis)
        node.fetch_pulse()
        worker = threading.Thread(target=node.loop, name="trials", daemon=True)
        worker.start()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (KeyError, ValueError, OSError, RuntimeError) as exc:
        print(f"{node_name}: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.stop()
            if worker is not None:
                worker.join(5.0)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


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
