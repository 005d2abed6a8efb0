"""Learner node: Trial -> (validate, supervise, law update, persist) -> Feedforward + LearningStatus.

Parameters: model (built-in plant whose control model builds the law; default lag) or model_file
(a plant description file, docs/your_machine.md), law (default: the plant's default law),
law_options (JSON object string), reference_file (default: the plant's or file's reference),
max_input (|u| bound of the published feedforward, on top of a file's input_limits; inf = none),
divergence_guard (bool), guard_patience,
guard_growth, converge_tolerance, state_file ('' = no persistence). Services: ~/reset
(std_srvs/Trigger), ~/hold (std_srvs/SetBool). A rejected trial is logged with its reason and
nothing is published from it; a failed update republishes the last good feedforward.
"""

from __future__ import annotations

import json
import math
import sys
import threading

import rclpy
from ilc_topics.qos import FEEDFORWARD_QOS, STATUS_QOS, TRIAL_QOS
from ilc_topics.validation import from_field, to_array
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ilc_core.supervisor import STATE_NAMES, Supervisor
from ilc_nodes.learning import LearnerCore, load_problem


class LearnerNode(Node):
    def __init__(self):
        super().__init__("learner")
        from std_srvs.srv import SetBool, Trigger

        from ilc_msgs.msg import Feedforward, LearningStatus, Trial

        self._Feedforward, self._Status = Feedforward, LearningStatus
        p = self.declare_parameter
        model = p("model", "").value
        model_file = p("model_file", "").value
        law = p("law", "").value
        options_text = p("law_options", "{}").value
        try:
            options = json.loads(options_text or "{}")
        except json.JSONDecodeError as exc:
            raise ValueError(f"law_options is not a JSON object: {exc}") from exc
        if not isinstance(options, dict):
            raise ValueError("law_options must be a JSON object, e.g. '{\"gain\": 0.5}'")
        supervisor = Supervisor(patience=int(p("guard_patience", 3).value),
                                growth_tolerance=float(p("guard_growth", 1.0).value),
                                converge_tolerance=float(p("converge_tolerance", 1e-3).value),
                                enabled=bool(p("divergence_guard", True).value))
        self.core = LearnerCore(load_problem(model, model_file), law, options,
                                reference_file=p("reference_file", "").value,
                                max_input=float(p("max_input", math.inf).value), supervisor=supervisor,
                                state_file=p("state_file", "").value)
        self.sample_time = float(self.core.setup.sample_time)
        self._lock = threading.Lock()
        self.ff_pub = self.create_publisher(Feedforward, "feedforward", FEEDFORWARD_QOS)
        self.status_pub = self.create_publisher(LearningStatus, "learning_status", STATUS_QOS)
        self.create_subscription(Trial, "trial", self._on_trial, TRIAL_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/hold", self._on_hold)
        c = self.core
        how = f"resumed from {c.state_file} at trial {c.next_trial}" if c.resumed else "fresh start"
        self.get_logger().info(f"learner: model {c.model}, law {c.law_name}, N={c.reference.size}, {how}")
        self._publish_feedforward()

    def _publish_feedforward(self) -> None:
        msg = self._Feedforward()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.plant = self.core.model
        msg.trial = self.core.next_trial
        msg.law = self.core.law_name
        msg.sample_time = self.sample_time
        msg.input = to_array(self.core.feedforward)
        self.ff_pub.publish(msg)

    # --- callbacks: wiring only ---------------------------------------------------------------
    def _on_trial(self, msg) -> None:
        with self._lock:
            out = self.core.process(int(msg.trial), msg.plant, from_field(msg.reference),
                                    from_field(msg.input), from_field(msg.output))
            if not out.accepted:
                # one call site per severity: rclpy refuses a call site whose severity changes between calls
                if out.duplicate:
                    self.get_logger().info(out.reason)
                else:
                    self.get_logger().error(out.reason)
                return
            self._publish_feedforward()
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
        if out.message:
            self.get_logger().warning(f"trial {out.trial}: {STATE_NAMES[out.state]}: {out.message}")

    def _on_reset(self, request, response):
        with self._lock:
            self.core.reset()
            self.core.save()
            self._publish_feedforward()
        response.success = True
        response.message = f"law {self.core.law_name} reset; initial input published for trial {self.core.next_trial}"
        self.get_logger().info(response.message)
        return response

    def _on_hold(self, request, response):
        with self._lock:
            self.core.hold(bool(request.data))
        response.success = True
        response.message = "learning held" if request.data else "learning resumed"
        self.get_logger().info(response.message)
        return response


def main(args=None):
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = LearnerNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (KeyError, ValueError, OSError) as exc:
        print(f"learner: {exc.args[0] if isinstance(exc, KeyError) else exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()
