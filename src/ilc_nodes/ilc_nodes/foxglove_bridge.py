"""Foxglove bridge node: a learner's live trials on a Foxglove WebSocket server, without a ROS install.

Subscribes to ``NS/learning_status`` and ``NS/trial`` (rclpy) and serves three JSON channels with the
``foxglove-sdk`` WebSocket server (protocol ``foxglove.sdk.v1``; docs/foxglove.md says which panel shows what):

- ``NS/learning_status``: one message per processed trial (trial, NRMSE, RMS/max error, update time,
  state, message, units);
- ``NS/learning_curve``: the last ``history`` trials' NRMSE / RMS error / update time as arrays, so a
  viewer that connects late sees the whole curve in one message;
- ``NS/trial``: the latest trial's time axis k*T [s], reference, output, error e = r - y and input.

The latest trial and curve are sent again when a client subscribes and has not had them live (Resends).
A Trial that cannot be shown (unequal array lengths, non-finite samples, a bad sample time, more than
``max_samples`` samples) is logged and reported to the viewers as a warning; the last good trial stays on
the channel.

Parameters (SPECS; ilc_topics.parameters): namespace, host (default 127.0.0.1: this machine only),
port (0 = any free port), history, max_samples. All are read-only at run time.
"""

from __future__ import annotations

import collections
import functools
import json
import math
import sys
import threading
import time

import numpy as np
import rclpy
from ilc_topics.node_main import run_node
from ilc_topics.parameters import Param, ParameterError, declare
from ilc_topics.qos import STATUS_QOS, STATUS_TOPIC, TRIAL_QOS, TRIAL_TOPIC
from ilc_topics.validation import from_field, vector_problem
from rclpy.node import Node

STATES = ("learning", "converged", "diverging", "held")  # LearningStatus.STATE_* in order
CURVE_TOPIC = "learning_curve"
RESEND_PERIOD = 0.1  # [s] how often the node checks for new subscribers to send the latest messages to

SPECS = [
    Param("namespace", "", "namespace of the learner and plant, e.g. /printhead ('' = this node's namespace)"),
    Param("host", "127.0.0.1", "address the WebSocket server binds to (127.0.0.1 = this machine only)"),
    Param("port", 8765, "TCP port of the WebSocket server (0 = any free port, logged)", minimum=0, maximum=65535),
    Param("history", 1000, "trials kept in the learning_curve channel", minimum=1, maximum=1_000_000),
    Param("max_samples", 200_000, "a Trial with more samples per signal is not forwarded (JSON size)",
          minimum=1, maximum=10_000_000),
]

_NUMBER = {"type": "number"}
_NULLABLE = {"type": ["number", "null"]}
_ARRAY = {"type": "array", "items": _NUMBER}
_STAMP = {"type": "object", "properties": {"stamp": {"type": "object", "properties": {
    "sec": {"type": "integer"}, "nsec": {"type": "integer"}}}}}
_UNITS = {"type": "object", "additionalProperties": {"type": "string"}}

STATUS_SCHEMA = {
    "type": "object", "title": "ilc_ros.LearningStatus",
    "description": "What the learner concluded from one trial (ilc_msgs/LearningStatus)",
    "properties": {
        "header": _STAMP, "plant": {"type": "string"}, "law": {"type": "string"}, "trial": {"type": "integer"},
        "nrmse": _NULLABLE, "error_rms": _NULLABLE, "error_max": _NULLABLE, "update_seconds": _NULLABLE,
        "state": {"type": "string", "enum": list(STATES) + ["unknown"]}, "state_code": {"type": "integer"},
        "message": {"type": "string"}, "units": _UNITS,
    },
}
CURVE_SCHEMA = {
    "type": "object", "title": "ilc_ros.LearningCurve",
    "description": "The last trials' learning status as arrays (one element per trial)",
    "properties": {
        "plant": {"type": "string"}, "law": {"type": "string"},
        "trial": {"type": "array", "items": {"type": "integer"}},
        "nrmse": {"type": "array", "items": _NULLABLE}, "error_rms": {"type": "array", "items": _NULLABLE},
        "update_seconds": {"type": "array", "items": _NULLABLE}, "units": _UNITS,
    },
}
TRIAL_SCHEMA = {
    "type": "object", "title": "ilc_ros.TrialSignals",
    "description": "One trial's signals on their time axis t(k) = k * sample_time (ilc_msgs/Trial)",
    "properties": {
        "header": _STAMP, "plant": {"type": "string"}, "trial": {"type": "integer"},
        "feedforward_trial": {"type": "integer"}, "stale": {"type": "boolean"},
        "sample_time": _NUMBER, "samples": {"type": "integer"},
        "time": _ARRAY, "reference": _ARRAY, "output": _ARRAY, "error": _ARRAY, "input": _ARRAY, "units": _UNITS,
    },
}


@functools.lru_cache(maxsize=64)
def _plant_units(plant: str) -> dict[str, str]:
    from sim_plants.registry import plant_units

    return plant_units(plant)


def _finite(value: float) -> float | None:
    """JSON has no NaN/inf: a non-finite number is sent as null."""
    value = float(value)
    return value if math.isfinite(value) else None


def _header(stamp) -> dict:
    return {"stamp": {"sec": int(stamp.sec), "nsec": int(stamp.nanosec)}}


def stamp_ns(stamp) -> int:
    """A builtin_interfaces/Time as nanoseconds; the wall clock when the stamp is unset (0)."""
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns > 0 else time.time_ns()


def status_record(msg) -> dict:
    """A LearningStatus message as the ``learning_status`` channel's JSON object (SI units, named in ``units``)."""
    unit = _plant_units(msg.plant).get("output", "")
    state = STATES[msg.state] if msg.state < len(STATES) else "unknown"
    return {"header": _header(msg.header.stamp), "plant": msg.plant, "law": msg.law, "trial": int(msg.trial),
            "nrmse": _finite(msg.nrmse), "error_rms": _finite(msg.error_rms), "error_max": _finite(msg.error_max),
            "update_seconds": _finite(msg.update_seconds), "state": state, "state_code": int(msg.state),
            "message": msg.message,
            "units": {"nrmse": "1", "error_rms": unit, "error_max": unit, "update_seconds": "s"}}


def trial_problem(msg, max_samples: int) -> str | None:
    """Why a Trial cannot be shown (None if it can): sizes, sample time [s], finite samples."""
    n = len(msg.reference)
    if n == 0:
        return "trial has no samples"
    if n > max_samples:
        return f"trial has {n} samples, more than max_samples = {max_samples}"
    for name in ("input", "output"):
        if len(getattr(msg, name)) != n:
            return f"{name} has {len(getattr(msg, name))} samples, reference has {n}"
    if not (math.isfinite(msg.sample_time) and msg.sample_time > 0):
        return f"sample time {msg.sample_time!r} s is not a finite positive number"
    return None


def trial_record(msg, max_samples: int) -> tuple[dict | None, str | None]:
    """(the ``trial`` channel's JSON object, None) for a good Trial, (None, reason) for one that is not."""
    problem = trial_problem(msg, max_samples)
    if problem:
        return None, problem
    n = len(msg.reference)
    r, u, y = (from_field(getattr(msg, name)) for name in ("reference", "input", "output"))
    for name, values in (("reference", r), ("input", u), ("output", y)):
        problem = vector_problem(name, values, n)
        if problem:
            return None, problem
    units = _plant_units(msg.plant)
    out_unit = units.get("output", "")
    record = {"header": _header(msg.header.stamp), "plant": msg.plant, "trial": int(msg.trial),
              "feedforward_trial": int(msg.feedforward_trial), "stale": bool(msg.stale),
              "sample_time": float(msg.sample_time), "samples": n,
              "time": (np.arange(n) * msg.sample_time).tolist(), "reference": r.tolist(), "output": y.tolist(),
              "error": (r - y).tolist(), "input": u.tolist(),  # e = r - y, as the learner's metrics
              "units": {"time": "s", "sample_time": "s", "reference": out_unit, "output": out_unit,
                        "error": out_unit, "input": units.get("input", "")}}
    return record, None


class LearningCurve:
    """The last ``size`` trials' status values; a trial index that goes back starts a new curve."""

    def __init__(self, size: int):
        self.rows: collections.deque = collections.deque(maxlen=size)
        self.plant = self.law = ""
        self.units: dict[str, str] = {}

    def add(self, record: dict) -> None:
        if self.rows and record["trial"] < self.rows[-1][0]:
            self.rows.clear()  # a restarted plant/learner: the old curve would fold back on itself
        elif self.rows and record["trial"] == self.rows[-1][0]:
            self.rows.pop()  # the same trial again (re-delivered history): keep the newest
        self.rows.append((record["trial"], record["nrmse"], record["error_rms"], record["update_seconds"]))
        self.plant, self.law = record["plant"], record["law"]
        self.units = {k: record["units"][k] for k in ("nrmse", "error_rms", "update_seconds")}

    def record(self) -> dict:
        columns = list(zip(*self.rows)) if self.rows else [(), (), (), ()]
        return {"plant": self.plant, "law": self.law, "trial": list(columns[0]), "nrmse": list(columns[1]),
                "error_rms": list(columns[2]), "update_seconds": list(columns[3]), "units": self.units}


def _encode(record: dict) -> bytes:
    return json.dumps(record, allow_nan=False, separators=(",", ":")).encode()


def resolve_namespace(value: str, node_namespace: str) -> str:
    """The topic prefix ('' or '/a/b') for parameter ``namespace`` = ``value`` (ParameterError if invalid)."""
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace

    ns = value or node_namespace
    if ns != "/":
        try:
            validate_namespace(ns)
        except InvalidNamespaceException as exc:
            reason = str(exc).splitlines()[0].split(": ", 1)[-1].rstrip(":")
            raise ParameterError(f"parameter namespace: {value!r} is not a ROS namespace ({reason}), "
                                 "e.g. /printhead") from None
    return ns.rstrip("/")


class Resends:
    """Which channels a new subscriber may lack the latest message of (subscriptions arrive on the server's
    thread, messages on the node's).

    A subscription remembers how many messages its channel had counted; at the next check the latest
    message is sent again only if none was counted since, i.e. none can have reached the subscriber live
    (counts only grow, so the last subscription's count decides for all of them).
    A message is counted before it is logged, so one logged just before a subscription is never missed (at
    worst a subscriber gets it twice). The WebSocket server is one sink: a resend reaches every subscriber
    of the channel.
    """

    def __init__(self):
        self.lock = threading.Lock()
        self.counted: collections.Counter[str] = collections.Counter()
        self.waiting: dict[str, int] = {}  # topic -> its count at the last subscription since the last check

    def log(self, channel, message: bytes, log_time: int) -> None:
        self.counted[channel.topic()] += 1
        channel.log(message, log_time=log_time)

    def subscribed(self, topic: str) -> None:
        with self.lock:
            self.waiting[topic] = self.counted[topic]

    def due(self) -> set[str]:
        """The topics whose latest message a subscriber may not have had; forgets the subscriptions."""
        with self.lock:
            topics = {topic for topic, count in self.waiting.items() if self.counted[topic] == count}
            self.waiting.clear()
        return topics


def _listener(resends: Resends):
    """A foxglove ServerListener that tells ``resends`` of every subscription."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client, channel) -> None:
            resends.subscribed(channel.topic)

    return Listener()


class FoxgloveBridge(Node):
    def __init__(self):
        super().__init__("foxglove_bridge")
        import foxglove

        from ilc_msgs.msg import LearningStatus, Trial

        self.fox = foxglove
        v = declare(self, SPECS)
        self.max_samples = v["max_samples"]
        ns = resolve_namespace(v["namespace"], self.get_namespace())
        self.curve = LearningCurve(v["history"])
        self.latest_trial: tuple[bytes, int] | None = None
        self.resends = Resends()
        self.server = self._start_server(foxglove, v["host"], v["port"], ns)
        self.channels = {name: foxglove.Channel(f"{ns}/{name}", schema=schema)
                         for name, schema in ((STATUS_TOPIC, STATUS_SCHEMA), (CURVE_TOPIC, CURVE_SCHEMA),
                                              (TRIAL_TOPIC, TRIAL_SCHEMA))}
        self.create_subscription(LearningStatus, f"{ns}/{STATUS_TOPIC}", self._on_status, STATUS_QOS)
        self.create_subscription(Trial, f"{ns}/{TRIAL_TOPIC}", self._on_trial, TRIAL_QOS)
        self.create_timer(RESEND_PERIOD, self._resend_latest)

    def _start_server(self, foxglove, host: str, port: int, ns: str):
        if not host:
            raise ParameterError("parameter host: an address is required, e.g. 127.0.0.1")
        try:
            server = foxglove.start_server(name=f"ilc-ros {ns or '/'}", host=host, port=port,
                                           server_listener=_listener(self.resends))
        except RuntimeError as exc:
            reason = str(exc).removeprefix("FoxgloveError: ")
            raise OSError(f"cannot serve on {host}:{port}: {reason}") from None
        if host not in ("127.0.0.1", "localhost", "::1"):
            self.get_logger().warning(f"serving on {host}: reachable from other machines; the Foxglove "
                                      "WebSocket protocol has no authentication")
        self.get_logger().info(f"serving ws://{host}:{server.port} (topics {ns}/{STATUS_TOPIC}, "
                               f"{ns}/{CURVE_TOPIC}, {ns}/{TRIAL_TOPIC}); open it in Foxglove: "
                               "Open connection > Foxglove WebSocket")
        return server

    def _on_status(self, msg) -> None:
        record = status_record(msg)
        log_time = stamp_ns(msg.header.stamp)
        self.channels[STATUS_TOPIC].log(_encode(record), log_time=log_time)
        self.curve.add(record)
        self.resends.log(self.channels[CURVE_TOPIC], _encode(self.curve.record()), log_time)

    def _on_trial(self, msg) -> None:
        record, problem = trial_record(msg, self.max_samples)
        if problem:
            text = f"trial {msg.trial} not shown: {problem}"
            self.get_logger().warning(text)
            self.server.publish_status(text, self.fox.StatusLevel.Warning, "bad_trial")
            return
        self.latest_trial = (_encode(record), stamp_ns(msg.header.stamp))
        self.resends.log(self.channels[TRIAL_TOPIC], *self.latest_trial)

    def _resend_latest(self) -> None:
        """Send the latest trial and curve again to subscribers that have not had them (views of the latest)."""
        due = self.resends.due()
        trial, curve = self.channels[TRIAL_TOPIC], self.channels[CURVE_TOPIC]
        if trial.topic() in due and self.latest_trial is not None:
            trial.log(self.latest_trial[0], log_time=self.latest_trial[1])
        if curve.topic() in due and self.curve.rows:
            curve.log(_encode(self.curve.record()), log_time=time.time_ns())

    def close(self) -> None:
        self.server.stop()
        for channel in self.channels.values():
            channel.close()


def _bridge() -> FoxgloveBridge:
    try:
        return FoxgloveBridge()
    except ImportError as exc:
        raise ValueError(f"{exc.name or exc} is not installed; the bridge needs the foxglove-sdk package "
                         "(requirements/common.txt)") from None


def main(args=None):
    sys.exit(run_node("foxglove_bridge", _bridge, rclpy.spin, finish=FoxgloveBridge.close, args=args))


if __name__ == "__main__":
    main()
