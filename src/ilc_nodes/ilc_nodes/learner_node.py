"""Learner node: Trial -> (validate, order, supervise, law update, persist) -> Feedforward + LearningStatus.

Parameters (``PARAMETERS``; all read-only, unknown names refused): model (built-in plant whose
control model builds the law; default lag) or model_file (a plant description file,
docs/your_machine.md), law (default: the plant's default law), law_options (JSON object string),
reference_file (default: the plant's or file's reference), max_input (|u| bound of the published
feedforward on top of the plant's input limits; inf = those limits alone), divergence_guard,
guard_patience, guard_growth, converge_tolerance, state_file ('' = no persistence),
max_trial_jump (how far ahead of the expected index a trial may be; the trial index rule is in
ilc_nodes.learning). Services: ~/reset (std_srvs/Trigger), ~/hold (std_srvs/SetBool).

A trial thread of the node takes the Trials itself (ilc_topics.thread_reader), the executor serves the
parameters and services; in a fleet host the executor's callback takes them (ilc_nodes.fleet).
A Trial is first judged by its index, plant name, sample time and array lengths, before any array
is copied; a rejected trial is logged at ERROR with its reason (a copy of a processed trial at
INFO) and nothing is published from it; a failed update republishes the last good feedforward.
Each processed trial is one INFO line ("trial 7: NRMSE 1.23e-03, update 4.1 ms, learning"),
plus a WARNING when the supervisor, the law or the trial order has something to say. A state
file that cannot be written during the run is logged at ERROR and learning goes on. A stop
(SIGINT/SIGTERM) writes what the state file lacks, then waits (at most 5 s) until every subscriber
acknowledged the feedforward and status published (ilc_topics.node_main.StopRequests).
"""

from __future__ import annotations

import json
import math
import sys
import threading

from ilc_topics.node_main import StopRequests, run_node
from ilc_topics.parameters import Param, ParameterError, declare
from ilc_topics.qos import FEEDFORWARD_QOS, STATUS_WRITER_QOS, TRIAL_QOS
from ilc_topics.thread_reader import ThreadReader
from ilc_topics.validation import from_field, to_array, trial_bytes_bound
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from ilc_core.supervisor import STATE_NAMES, Supervisor
from ilc_nodes.learning import DEFAULT_MAX_TRIAL_JUMP, MAX_SAVE_EVERY, TRIAL_LIMIT, LearnerCore, load_problem
from ilc_topics import log_line

PARAMETERS = [
    Param("model", "", "built-in plant whose control model builds the law ('' = lag, or model_file)"),
    Param("model_file", "", "plant description file (docs/your_machine.md); excludes model"),
    Param("law", "", "learning law ('' = the plant's default law)"),
    Param("law_options", "{}", "law options as a JSON object string, e.g. {\"gain\": 0.5}"),
    Param("reference_file", "", "reference samples file, .csv or .npy ('' = the plant's reference)"),
    Param("max_input", math.inf, "bound on |u| of the published feedforward, on top of the plant's input limits "
          "(inf = those limits alone)", unit="input units", above=0.0),
    Param("divergence_guard", True, "roll back to the best feedforward and hold when the NRMSE keeps growing"),
    Param("guard_patience", 3, "trials of consecutive NRMSE growth before the guard acts", minimum=1,
          maximum=1_000_000),
    Param("guard_growth", 1.0, "relative margin above the best NRMSE before the guard acts (1.0 = twice the best)",
          minimum=0.0),
    Param("converge_tolerance", 1e-3, "relative NRMSE change below which (3 trials in a row) the state is converged",
          minimum=0.0),
    Param("state_file", "", "state file (.npz) written after every state_save_every-th update and at a stop "
          "('' = no persistence)"),
    Param("state_save_every", 1, "write the state file after every n-th update; a restarted learner learns the "
          "trials since from the plant's Trial history again", unit="trials", minimum=1, maximum=MAX_SAVE_EVERY),
    Param("max_trial_jump", DEFAULT_MAX_TRIAL_JUMP, "how many trials ahead of the expected one a trial index may "
          "be; a larger jump is followed only when the next trial confirms it", unit="trials", minimum=0,
          maximum=TRIAL_LIMIT - 1),
]


def law_options(text: str) -> dict:
    """The law_options parameter: a JSON object string -> dict (ParameterError otherwise)."""
    try:
        options = json.loads(text or "{}")
    except json.JSONDecodeError as exc:
        raise ParameterError(f"parameter law_options: not JSON ({exc}); expected an object such as "
                             "'{\"gain\": 0.5}'") from None
    if not isinstance(options, dict):
        raise ParameterError(f"parameter law_options: expected a JSON object such as '{{\"gain\": 0.5}}', got "
                             f"{type(options).__name__}")
    return options


class LearnerNode(Node):
    """``thread_reader``: a trial thread of its own takes and processes the Trials (``take_trials``;
    ilc_topics.thread_reader; the node runs alone in its process); otherwise the executor's callback does
    (a fleet host)."""

    def __init__(self, thread_reader: bool = False):
        super().__init__("learner")
        from std_srvs.srv import SetBool, Trigger

        from ilc_msgs.msg import Feedforward, LearningStatus, Trial

        self._Feedforward, self._Status, self._Trial = Feedforward, LearningStatus, Trial
        v = declare(self, PARAMETERS)
        supervisor = Supervisor(patience=v["guard_patience"], growth_tolerance=v["guard_growth"],
                                converge_tolerance=v["converge_tolerance"], enabled=v["divergence_guard"])
        self.core = LearnerCore(load_problem(v["model"], v["model_file"]), v["law"], law_options(v["law_options"]),
                                reference_file=v["reference_file"], max_input=v["max_input"],
                                supervisor=supervisor, state_file=v["state_file"],
                                max_trial_jump=v["max_trial_jump"], save_every=v["state_save_every"])
        self._lock = threading.Lock()
        self.failure: BaseException | None = None  # what ended the trial thread (thread_reader)
        self.ff_pub = self.create_publisher(Feedforward, "feedforward", FEEDFORWARD_QOS)
        self.status_pub = self.create_publisher(LearningStatus, "learning_status", STATUS_WRITER_QOS)
        # raw: a Trial is judged by its serialised size before it is deserialised (a 240 MB message is refused
        # without the copies deserialisation makes)
        self._max_trial_bytes = trial_bytes_bound(self.core.reference.size)
        if thread_reader:
            self._reader = ThreadReader(self)
            self._reader.subscribe(Trial, "trial", TRIAL_QOS, raw=True)
        else:
            self._reader = None
            self.create_subscription(Trial, "trial", self._on_trial, TRIAL_QOS, raw=True)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/hold", self._on_hold)
        c = self.core
        how = f"resumed from {c.state_file} at trial {c.next_trial}" if c.resumed else "fresh start"
        lo, hi = c.input_bounds
        self.get_logger().info(f"learner: model {c.model}, law {c.law_name}, N={c.reference.size}, "
                               f"input bounds [{lo:g}, {hi:g}], {how}")
        self._publish_feedforward()

    def _publish_feedforward(self) -> None:
        msg = self._Feedforward()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.plant = self.core.model
        msg.trial = self.core.next_trial
        msg.law = self.core.law_name
        msg.sample_time = self.core.sample_time
        msg.input = to_array(self.core.feedforward)
        self.ff_pub.publish(msg)

    def take_trials(self, stopped) -> None:
        """The trial thread (thread_reader): process every Trial as it arrives until ``stopped()``; an
        exception ends it and is kept in ``failure`` (the main thread raises it, as an executor would)."""
        try:
            while not stopped():
                for _, data, _ in self._reader.take(StopRequests.PERIOD):
                    self._on_trial(data)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            self.failure = exc

    # --- callbacks: wiring only ---------------------------------------------------------------
    def _on_trial(self, data: bytes) -> None:
        if len(data) > self._max_trial_bytes:
            self.get_logger().error(f"trial message rejected unread: {len(data)} bytes, a Trial of N="
                                    f"{self.core.reference.size} takes at most {self._max_trial_bytes}")
            return
        msg = deserialize_message(data, self._Trial)
        with self._lock:
            out = self._process(msg)
            if not out.accepted:
                self._log_rejected(out)
                return
            if out.save_error:
                self.get_logger().error(f"trial {out.trial}: {out.save_error}; learning goes on")
            self._publish_feedforward()
        self._publish_status(out)
        log_line.info(self.get_logger(), f"trial {out.trial}: NRMSE {out.metrics['nrmse']:.2e}, update "
                                         f"{1e3 * out.update_seconds:.1f} ms, {STATE_NAMES[out.state]}")
        if out.message:
            self.get_logger().warning(f"trial {out.trial}: {STATE_NAMES[out.state]}: {out.message}"
                                      + self._publishers_note(out))

    def _process(self, msg):
        """The core's outcome for a Trial message; its sizes are checked before its arrays are copied."""
        trial, sample_time = int(msg.trial), float(msg.sample_time)
        lengths = {"reference": len(msg.reference), "input": len(msg.input), "output": len(msg.output)}
        refused = self.core.screen(trial, msg.plant, sample_time, lengths)
        if refused is not None:
            return refused
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        return self.core.process(trial, msg.plant, sample_time, from_field(msg.reference), from_field(msg.input),
                                 from_field(msg.output), stamp_ns=stamp_ns)

    def _log_rejected(self, out) -> None:
        # one call site per severity: rclpy refuses a call site whose severity changes between calls
        if out.duplicate:
            self.get_logger().info(out.reason)
        else:
            self.get_logger().error(out.reason)

    def _publishers_note(self, out) -> str:
        count = self.count_publishers(self.resolve_topic_name("trial")) if out.renumbered else 0
        return f" ({count} publishers on trial: a second plant in this namespace?)" if count > 1 else ""

    def _publish_status(self, out) -> None:
        status = self._Status()
        status.header.stamp = self.get_clock().now().to_msg()
        status.plant = self.core.model
        status.trial = out.trial
        status.law = self.core.law_name
        status.error_rms = out.metrics["rms"]
        status.error_max = out.metrics["max_abs"]
        status.nrmse = out.metrics["nrmse"]
        status.update_seconds = out.update_seconds
        status.state = out.state
        status.message = out.message
        self.status_pub.publish(status)

    def _on_reset(self, request, response):
        with self._lock:
            self.core.reset()
            save_error = self.core.save()
            self._publish_feedforward()
        response.success = True
        response.message = f"law {self.core.law_name} reset; initial input published for trial {self.core.next_trial}"
        self.get_logger().info(response.message)
        if save_error:
            self.get_logger().error(f"reset: {save_error}")
        return response

    def flush_state(self) -> None:
        """At a stop: write what the state file lacks (state_save_every > 1)."""
        with self._lock:
            reason = self.core.flush()
        if reason:
            print(f"learner: at the stop: {reason}", file=sys.stderr)

    def published(self) -> list:
        """The publishers whose samples a clean stop delivers (StopRequests.deliver)."""
        return [self.ff_pub, self.status_pub]

    def _on_hold(self, request, response):
        with self._lock:
            save_error = self.core.hold(bool(request.data))
        response.success = True
        response.message = "learning held" if request.data else "learning resumed"
        self.get_logger().info(response.message)
        if save_error:
            self.get_logger().error(f"hold: {save_error}")
        return response


def main(args=None):
    stop = StopRequests()

    trials: list[threading.Thread] = []

    def spin(node: LearnerNode) -> None:
        executor = SingleThreadedExecutor()  # the services and timers; the trial thread takes the Trials
        executor.add_node(node)
        trials.append(stop.start_worker(node.take_trials, "trials", stop.stop.is_set))
        stop.spin(executor, lambda: not trials[0].is_alive())  # finish ends the trial thread, saves, delivers
        if node.failure is not None:
            raise node.failure

    def finish(node: LearnerNode) -> None:
        stop.stop.set()
        for thread in trials:
            thread.join()
        node.flush_state()
        stop.deliver([node])

    sys.exit(run_node("learner", lambda: LearnerNode(thread_reader=True), spin, finish=finish, args=args,
                      stop=stop))


if __name__ == "__main__":
    main()
