"""The Foxglove bridge node against real processes and a Foxglove WebSocket client (protocol foxglove.sdk.v1).

The client speaks the protocol itself (websockets): it reads the server's `advertise`, sends `subscribe`
and decodes the binary MESSAGE_DATA frames (opcode 0x01, uint32 subscription id, uint64 log time, JSON).
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time

import numpy as np
import pytest
from ilc_topics.qos import TRIAL_QOS
from ilc_topics.validation import to_array
from websockets.sync.client import connect

from ilc_msgs.msg import LearningStatus, Trial
from ilc_nodes.foxglove_bridge import LearningCurve, Resends, status_record, trial_record
from ilc_nodes.graph import node_command, ros_args

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]

SUBPROTOCOL = "foxglove.sdk.v1"


class Output:
    """Lines of a child process's merged stdout/stderr, read in a thread."""

    def __init__(self, proc):
        self.lines: list[str] = []
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc):
        for line in proc.stdout:
            self.lines.append(line)

    def text(self) -> str:
        return "".join(self.lines)


def start_bridge(procs, ns: str, *extra: str):
    proc = procs.start(node_command("foxglove_bridge") + ros_args("", {"namespace": ns, "port": 0}) + list(extra))
    out = Output(proc)
    deadline = time.monotonic() + 60
    while "serving ws://127.0.0.1:" not in out.text():
        assert proc.poll() is None and time.monotonic() < deadline, out.text()
        time.sleep(0.05)
    port = int(out.text().split("serving ws://127.0.0.1:", 1)[1].split()[0])
    return proc, out, port


class FoxgloveClient:
    """Subscribes to every advertised channel; ``messages[topic]`` holds the decoded JSON objects."""

    def __init__(self, port: int):
        self.topics: dict[int, str] = {}
        self.messages: dict[str, list] = {}
        self.statuses: list[dict] = []
        self.ws = None
        self.connected = threading.Event()
        threading.Thread(target=self._run, args=(port,), daemon=True).start()
        assert self.connected.wait(30), "no WebSocket connection"
        assert self.ws.subprotocol == SUBPROTOCOL

    def _run(self, port: int):
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None) as ws:
            self.ws = ws
            self.connected.set()
            try:
                for frame in ws:
                    self._handle(frame)
            except Exception:  # connection closed by the test or the server
                pass

    def _handle(self, frame):
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "advertise":
                subs = []
                for channel in msg["channels"]:
                    sub_id = len(self.topics) + 1
                    self.topics[sub_id] = channel["topic"]
                    assert channel["encoding"] == "json" and channel["schemaEncoding"] == "jsonschema"
                    subs.append({"id": sub_id, "channelId": channel["id"]})
                self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif msg["op"] == "status":
                self.statuses.append(msg)
            return
        assert frame[0] == 0x01  # MESSAGE_DATA
        sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
        self.messages.setdefault(self.topics[sub_id], []).append((log_time, json.loads(frame[13:])))

    def get(self, topic: str) -> list[dict]:
        return [m for _, m in self.messages.get(topic, [])]

    def close(self):
        self.ws.close()


def wait(predicate, timeout=60.0, what="condition"):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def trial_msg(k: int, n: int = 50, sample_time: float = 1e-3, **arrays) -> Trial:
    msg = Trial()
    msg.plant, msg.trial, msg.sample_time, msg.feedforward_trial = "lag", k, sample_time, k - 1
    rng = np.random.default_rng(k)
    for name in ("reference", "input", "output"):
        setattr(msg, name, to_array(arrays.get(name, rng.standard_normal(n))))
    return msg


# --- the conversions, in process ---

def test_trial_record_arrays_time_axis_and_error():
    msg = trial_msg(4, n=37, sample_time=2.5e-4)
    record, problem = trial_record(msg, max_samples=1000)
    assert problem is None and record["samples"] == 37 and record["trial"] == 4 and record["feedforward_trial"] == 3
    r, u, y = (np.frombuffer(getattr(msg, name)) for name in ("reference", "input", "output"))
    assert record["reference"] == r.tolist() and record["input"] == u.tolist() and record["output"] == y.tolist()
    np.testing.assert_allclose(record["error"], r - y, rtol=0, atol=0)
    np.testing.assert_allclose(record["time"], [k * 2.5e-4 for k in range(37)], rtol=1e-15)
    assert json.loads(json.dumps(record)) == record  # plain JSON, exact floats


def test_trial_record_refuses_what_cannot_be_shown():
    cases = [
        (trial_msg(1, input=np.zeros(49)), "input has 49 samples, reference has 50"),
        (trial_msg(1, output=np.r_[np.zeros(10), math.nan, np.zeros(39)]),
         "output has 1 non-finite sample(s), first at k=10"),
        (trial_msg(1, sample_time=0.0), "sample time 0.0 s is not a finite positive number"),
        (trial_msg(1, n=0), "trial has no samples"),
        (trial_msg(1, n=60), "trial has 60 samples, more than max_samples = 59"),
    ]
    for msg, reason in cases:
        assert trial_record(msg, max_samples=59) == (None, reason)


def test_status_record_sends_non_finite_numbers_as_null_and_names_the_state():
    msg = LearningStatus()
    msg.plant, msg.law, msg.trial, msg.nrmse, msg.error_rms, msg.state = "printhead", "ililc", 7, math.nan, 2e-6, 3
    record = status_record(msg)
    assert record["nrmse"] is None and record["error_rms"] == 2e-6 and record["state"] == "held"
    assert record["units"]["error_rms"] == "m" and record["units"]["update_seconds"] == "s"
    json.dumps(record, allow_nan=False)


def test_learning_curve_keeps_history_replaces_repeats_and_restarts():
    def status(trial, nrmse):
        return {"trial": trial, "nrmse": nrmse, "error_rms": 2 * nrmse, "update_seconds": 0.0, "plant": "lag",
                "law": "ptype", "units": {"nrmse": "1", "error_rms": "", "update_seconds": "s"}}

    curve = LearningCurve(size=3)
    for trial, nrmse in ((0, 1.0), (1, 0.5), (2, 0.25), (2, 0.2), (3, 0.1)):
        curve.add(status(trial, nrmse))
    assert curve.record()["trial"] == [1, 2, 3] and curve.record()["nrmse"] == [0.5, 0.2, 0.1]
    assert curve.record()["error_rms"] == [1.0, 0.4, 0.2]
    curve.add(status(0, 0.9))  # a restarted plant
    assert curve.record()["trial"] == [0] and curve.record()["nrmse"] == [0.9]


def test_resends_only_what_a_new_subscriber_cannot_have_had_live():
    class Channel:
        def __init__(self, topic):
            self.name, self.sent = topic, []

        def topic(self):  # as foxglove.Channel
            return self.name

        def log(self, message, log_time):
            self.sent.append(message)

    trial, curve = Channel("/ns/trial"), Channel("/ns/learning_curve")
    resends = Resends()
    resends.log(trial, b"t0", 0)
    resends.subscribed("/ns/trial")  # subscribed after t0: needs it again
    resends.subscribed("/ns/learning_curve")  # nothing logged yet, nothing newer either: due (empty curve)
    assert resends.due() == {"/ns/trial", "/ns/learning_curve"}
    assert resends.due() == set()  # the subscriptions are forgotten once served
    resends.subscribed("/ns/trial")
    resends.log(trial, b"t1", 1)  # reached the subscriber live
    assert resends.due() == set()
    resends.subscribed("/ns/trial")  # one early subscriber (had t1 live) and one late: the late one needs t2
    resends.log(trial, b"t2", 2)
    resends.subscribed("/ns/trial")
    assert resends.due() == {"/ns/trial"} and trial.sent == [b"t0", b"t1", b"t2"] and curve.sent == []


# --- real processes ---

def test_bridge_serves_learning_and_trials_of_a_live_graph(procs, monitor, tmp_path):
    ns = "/lagfox"
    bridge, out, port = start_bridge(procs, ns)
    client = FoxgloveClient(port)
    wait(lambda: len(client.topics) == 3, 30, "advertise")
    assert set(client.topics.values()) == {f"{ns}/learning_status", f"{ns}/learning_curve", f"{ns}/trial"}
    monitor.subscribe(f"{ns}/trial", Trial, TRIAL_QOS)
    # the plant starts when the learner, the bridge and the monitor all subscribe to its trials
    for node, params in (("plant", {"plant": "lag", "trial_period": 0.15, "wait_for_subscribers": 3}),
                         ("learner", {"model": "lag"})):
        log = open(tmp_path / f"{node}.log", "w")
        procs.start(node_command(node) + ros_args(ns, params), stdout=log)
        log.close()
    wait(lambda: len(client.get(f"{ns}/learning_status")) >= 6, 90, "six learning statuses")
    status = client.get(f"{ns}/learning_status")
    trials = [s["trial"] for s in status]
    assert trials == sorted(set(trials)) and trials[0] == 0  # indices increase, from the first trial
    assert status[5]["nrmse"] < 0.1 * status[0]["nrmse"]  # P-type on lag learns fast
    assert {s["state"] for s in status} <= {"learning", "converged"} and status[0]["law"] == "ptype"
    curve = client.get(f"{ns}/learning_curve")[-1]
    assert curve["trial"][:6] == trials[:6] and curve["nrmse"][:6] == [s["nrmse"] for s in status[:6]]

    wait(lambda: len(client.get(f"{ns}/trial")) >= 3, 30, "three trials")
    ros_trials = {m.trial: m for m in monitor.messages(f"{ns}/trial")}
    for record in client.get(f"{ns}/trial"):
        msg = ros_trials[record["trial"]]
        n = len(msg.reference)
        assert record["samples"] == n and all(len(record[k]) == n for k in ("time", "reference", "output",
                                                                            "error", "input"))
        assert record["reference"] == list(msg.reference) and record["output"] == list(msg.output)
        assert record["input"] == list(msg.input) and record["sample_time"] == msg.sample_time
        assert record["time"][-1] == pytest.approx((n - 1) * msg.sample_time, rel=1e-12)
    client.close()

    assert procs.stop(bridge) == 0
    assert "Traceback" not in out.text()
    with pytest.raises(OSError):  # the server is gone with the node
        connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=5)


def test_bad_trials_never_stop_the_bridge_and_a_late_viewer_gets_the_latest(procs, monitor):
    ns = "/foxbad"
    bridge, out, port = start_bridge(procs, ns, "-p", "max_samples:=1000")
    pub = monitor.publisher(f"{ns}/trial", Trial, TRIAL_QOS)
    monitor.wait_for(lambda: pub.get_subscription_count() > 0, 30, "bridge subscribed")
    early = FoxgloveClient(port)
    wait(lambda: len(early.topics) == 3, 30, "advertise")
    pub.publish(trial_msg(0, n=40, input=np.zeros(39)))
    pub.publish(trial_msg(1, n=40, output=np.full(40, math.inf)))
    pub.publish(trial_msg(2, n=1001))
    pub.publish(trial_msg(3, n=40))
    wait(lambda: len(early.get(f"{ns}/trial")) >= 1, 30, "the good trial")
    wait(lambda: len(early.statuses) >= 3, 30, "three warnings")
    assert [m["trial"] for m in early.get(f"{ns}/trial")] == [3]
    warnings = [s["message"] for s in early.statuses]
    assert warnings[:3] == ["trial 0 not shown: input has 39 samples, reference has 40",
                            "trial 1 not shown: output has 40 non-finite sample(s), first at k=0",
                            "trial 2 not shown: trial has 1001 samples, more than max_samples = 1000"]
    assert all(s["level"] == 1 for s in early.statuses)  # warning
    early.close()

    late = FoxgloveClient(port)  # nothing is published any more: it gets the latest trial on subscribing
    wait(lambda: len(late.get(f"{ns}/trial")) >= 1, 30, "the latest trial for a late viewer")
    assert late.get(f"{ns}/trial")[0] == early.get(f"{ns}/trial")[0]
    late.close()
    assert bridge.poll() is None and "Traceback" not in out.text()
    assert procs.stop(bridge) == 0


@pytest.mark.parametrize("args, message", [
    (["-p", "port:=70000"], "foxglove_bridge: parameter port: 70000 is out of range (>= 0, <= 65535)"),
    (["-p", "namespace:=printhead"],
     "foxglove_bridge: parameter namespace: 'printhead' is not a ROS namespace (namespace must be absolute, "
     "it must lead with a '/'), e.g. /printhead"),
    (["-p", "prot:=1"], "foxglove_bridge: unknown parameter prot for node foxglove_bridge"),
    (["-p", "host:=no.such.host.invalid"], "foxglove_bridge: cannot serve on no.such.host.invalid:8765:"),
])
def test_bad_parameters_are_one_line(procs, args, message):
    p = procs.start(node_command("foxglove_bridge") + ["--ros-args", *args])
    text, _ = p.communicate(timeout=60)
    assert p.returncode == 1 and text.startswith(message) and "Traceback" not in text, text


def test_port_in_use_is_one_line(procs):
    bridge, _, port = start_bridge(procs, "/foxport")
    p = procs.start(node_command("foxglove_bridge") + ["--ros-args", "-p", f"port:={port}"])
    text, _ = p.communicate(timeout=60)
    assert p.returncode == 1 and "Traceback" not in text
    assert text.startswith(f"foxglove_bridge: cannot serve on 127.0.0.1:{port}: Failed to bind port"), text
    assert procs.stop(bridge) == 0
