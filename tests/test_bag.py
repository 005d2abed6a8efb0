"""The MCAP bag module and the trial logger: readable by `mcap` and by the independent `rosbags`.

Unit part: BagWriter files (complete and cut short) read back by both libraries. Process part:
a real trial_logger stopped by SIGTERM (complete bag) and by SIGKILL (everything up to the
last complete chunk readable; `reindex` makes it acceptable to strict readers).
"""

from __future__ import annotations

import pathlib
import signal
import time

import numpy as np
import pytest
from ilc_topics.validation import to_array
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message

from ilc_nodes import bag as bagmod


def trial_msg(k: int, n: int = 50):
    from ilc_msgs.msg import Trial

    m = Trial()
    m.header.stamp.sec = 1000 + k
    m.plant = "lag"
    m.trial = k
    m.sample_time = 1e-3
    m.feedforward_trial = k
    m.reference = to_array(np.linspace(0, 1, n))
    m.input = to_array(np.full(n, 0.1 * k))
    m.output = to_array(np.sin(np.arange(n) + k))
    return m


def write_bag(directory, count: int, chunk_size: int = 1 << 20, flush_every: int = 0, close: bool = True):
    w = bagmod.BagWriter(directory, chunk_size=chunk_size)
    cid = w.add_topic("/lag/trial", "ilc_msgs/msg/Trial")
    for k in range(count):
        w.write(cid, serialize_message(trial_msg(k)), 10**9 * (1000 + k))
        if flush_every and (k + 1) % flush_every == 0:
            w.flush()
    if close:
        w.close()
    return w


def read_with_mcap(path) -> list:
    with open(bagmod.mcap_path(path), "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        return [(ch.topic, schema.name, schema.encoding, msg) for schema, ch, _, msg in reader.iter_decoded_messages()]


def read_with_rosbags(directory) -> list:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    out = []
    with Reader(pathlib.Path(directory)) as reader:
        types = {}
        for c in reader.connections:
            types.update(get_types_from_msg(c.msgdef.data, c.msgtype))  # needs the FULL definition
        store.register(types)
        for c, _, raw in reader.messages():
            out.append((c.topic, store.deserialize_cdr(raw, c.msgtype)))
    return out


def test_full_definition_includes_dependencies():
    text = bagmod.full_definition("ilc_msgs/msg/Trial")
    assert text.startswith("# One completed trial")
    assert "\nMSG: std_msgs/Header\n" in text and "\nMSG: builtin_interfaces/Time\n" in text
    assert text.count("=" * 80) == 2


def test_complete_bag_read_by_mcap_and_rosbags(tmp_path):
    write_bag(tmp_path / "b", 12, chunk_size=2000)
    meta = (tmp_path / "b" / "metadata.yaml").read_text()
    assert "storage_identifier: mcap" in meta and "message_count: 12" in meta
    decoded = read_with_mcap(tmp_path / "b")
    assert [m.trial for _, _, _, m in decoded] == list(range(12))
    assert {(t, s, e) for t, s, e, _ in decoded} == {("/lag/trial", "ilc_msgs/msg/Trial", "ros2msg")}
    rb = read_with_rosbags(tmp_path / "b")
    assert [m.trial for _, m in rb] == list(range(12))
    np.testing.assert_array_equal(rb[5][1].input, np.full(50, 0.5))
    assert rb[3][1].header.stamp.sec == 1003


def test_cut_short_bag_readable_up_to_last_complete_chunk(tmp_path):
    w = write_bag(tmp_path / "b", 9, chunk_size=1 << 30, flush_every=3, close=False)  # 3 chunks of 3
    path = bagmod.mcap_path(tmp_path / "b")
    size = path.stat().st_size
    cid = w.topics["/lag/trial"]["id"]
    for k in range(9, 11):
        w.write(cid, serialize_message(trial_msg(k)), 10**9 * (1000 + k))
    w.flush()
    data = path.read_bytes()
    path.write_bytes(data[: size + (len(data) - size) // 2])  # the 4th chunk is cut in half (a crash)
    result = bagmod.read_bag(tmp_path / "b")
    assert not result.complete and result.error
    assert len(result.messages) == 9
    from rosbags.rosbag2 import ReaderError

    with pytest.raises(ReaderError):
        read_with_rosbags(tmp_path / "b")  # strict reader: no footer
    bagmod.reindex(tmp_path / "b")
    assert [m.trial for _, m in read_with_rosbags(tmp_path / "b")] == list(range(9))
    assert [m.trial for *_, m in read_with_mcap(tmp_path / "b")] == list(range(9))


def scripted_writes(w, messages) -> None:
    """The same calls on mcap's Writer and on the bag's writer: two channels, a flush mid-way."""
    w.start(profile="ros2", library="ilc_nodes.bag")
    sid = w.register_schema(name="ilc_msgs/msg/Trial", encoding="ros2msg", data=b"int64 trial")
    w.register_channel(topic="/a/trial", message_encoding="cdr", schema_id=sid, metadata={"offered_qos_profiles": "x"})
    w.register_channel(topic="/b/trial", message_encoding="cdr", schema_id=sid, metadata={})
    for i, (cid, t, data) in enumerate(messages):
        w.add_message(channel_id=cid, log_time=t, data=data, publish_time=t + 1, sequence=i)
        if i == 7:
            w.flush()
    w.finish()


def random_messages(count=25, seed=1):
    rng = np.random.default_rng(seed)  # sizes 0..300 kB, times out of order, two channels
    return [(1 + k % 2, 10**9 * (10 - k % 3) + k, rng.bytes(int(rng.integers(0, 300_000)))) for k in range(count)]


def test_writer_is_byte_identical_to_mcap_library_uncompressed(tmp_path):
    import io

    from mcap.writer import CompressionType, Writer

    messages = random_messages()
    ref = io.BytesIO()
    scripted_writes(Writer(ref, chunk_size=500_000, compression=CompressionType.NONE), messages)
    fh = bagmod._File(tmp_path / "mine.mcap")
    scripted_writes(bagmod._McapWriter(fh, 500_000, "none"), messages)
    fh.close()
    assert (tmp_path / "mine.mcap").read_bytes() == ref.getvalue()


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_writer_read_back_by_mcap_library(tmp_path, compression):
    messages = random_messages()
    fh = bagmod._File(tmp_path / "c.mcap")
    scripted_writes(bagmod._McapWriter(fh, 500_000, compression), messages)
    fh.close()
    with open(tmp_path / "c.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        got = [(ch.id, m.log_time, m.publish_time, m.sequence, m.data)
               for _, ch, m in reader.iter_messages(log_time_order=False)]
    assert got == [(c, t, t + 1, i, d) for i, (c, t, d) in enumerate(messages)]
    assert summary.statistics.message_count == 25 and summary.statistics.channel_message_counts == {1: 13, 2: 12}
    assert {ci.compression for ci in summary.chunk_indexes} == {compression}
    assert sum(ci.compressed_size for ci in summary.chunk_indexes) < sum(len(d) for *_, d in messages) * 1.01
    assert bagmod.read_bag(tmp_path / "c.mcap").complete  # CRCs of every chunk checked


# --- the logger process -------------------------------------------------------------------------
@pytest.fixture
def graph(procs, tmp_path):
    from ilc_nodes.graph import node_command, ros_args

    def start(label, node, ns="", params=None):
        log = open(tmp_path / f"{label}.log", "w")
        p = procs.start(node_command(node) + ros_args(ns, params or {}), stdout=log)
        log.close()
        return p

    return start


def logged_trials(directory) -> list[int]:
    from rclpy.serialization import deserialize_message

    from ilc_msgs.msg import Trial

    return sorted({deserialize_message(m.data, Trial).trial
                   for m in bagmod.read_bag(directory).messages if m.msgtype == "ilc_msgs/msg/Trial"})


def run_logged_graph(graph, tmp_path, min_trials: int):
    out = tmp_path / "bag"
    logger = graph("logger", "trial_logger", params={"output": str(out), "flush_period": 0.2})
    graph("learner", "learner", "/lag", {"model": "lag"})
    graph("plant", "plant", "/lag", {"plant": "lag", "trial_period": 0.05, "wait_for_subscribers": 2,
                                     "feedforward_timeout": 5.0})
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # the bag is flushed every 0.2 s: watch it grow on disk
        time.sleep(0.3)
        got = logged_trials(out) if bagmod.mcap_path(out).exists() else []
        if len(got) >= min_trials:
            return logger, out, got
    raise AssertionError(f"fewer than {min_trials} trials logged within 60 s; see {tmp_path}")


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_logger_sigterm_leaves_complete_bag(procs, graph, tmp_path):
    logger, out, _ = run_logged_graph(graph, tmp_path, 8)
    assert procs.stop(logger, signal.SIGTERM) == 0
    assert "finalised" in (tmp_path / "logger.log").read_text()
    result = bagmod.read_bag(out)
    assert result.complete
    rb = read_with_rosbags(out)
    mc = read_with_mcap(out)
    assert len(rb) == len(mc) == len(result.messages)
    trials = [m.trial for t, m in rb if t == "/lag/trial"]
    assert trials == list(range(len(trials))) and len(trials) >= 8  # no trial dropped, none twice
    assert {t for t, _ in rb} == {"/lag/trial", "/lag/feedforward", "/lag/learning_status"}


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_logger_sigkill_leaves_bag_readable_to_last_chunk(procs, graph, tmp_path):
    logger, out, seen = run_logged_graph(graph, tmp_path, 8)
    procs.stop(logger, signal.SIGKILL)
    result = bagmod.read_bag(out)
    assert not result.complete  # no summary/footer after SIGKILL ...
    mc_trials = logged_trials(out)  # ... but every complete chunk reads back
    assert mc_trials[: len(seen)] == seen and mc_trials == list(range(len(mc_trials)))
    bagmod.reindex(out)  # the local `ros2 bag reindex`; then strict readers accept it
    rb = read_with_rosbags(out)
    assert [m.trial for t, m in rb if t == "/lag/trial"] == mc_trials
    assert len(read_with_mcap(out)) == len(rb) == len(result.messages)


def test_topics_added_while_another_thread_writes_keep_the_bag_consistent(tmp_path):
    """The trial logger registers topics on its executor thread while its writer thread writes and
    flushes (ilc demo --fleet: a topic per channel): every channel record precedes its messages."""
    import threading

    from ilc_nodes.bag import BagWriter, read_bag

    w = BagWriter(tmp_path / "bag", chunk_size=1 << 12)
    first = w.add_topic("/c000/trial", "ilc_msgs/msg/Trial")
    payload = bytes(range(256)) * 8
    ids = []

    def add_topics():
        for i in range(1, 200):
            ids.append(w.add_topic(f"/c{i:03d}/trial", "ilc_msgs/msg/Trial"))

    adder = threading.Thread(target=add_topics)
    adder.start()
    n = 0
    while adder.is_alive() or n < 400:
        w.write(ids[-1] if ids and n % 2 else first, payload, 10**9 + n)
        n += 1
        if n % 50 == 0:
            w.flush()
    adder.join()
    w.close()
    result = read_bag(tmp_path / "bag")
    assert result.complete and len(result.messages) == n and len(result.topics) == 200
