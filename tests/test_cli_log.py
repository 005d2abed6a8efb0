"""`ilc log info|export|plot|reindex` on a bag of real trials (lag plant + P-type law, written with BagWriter)."""

from __future__ import annotations

import csv
import json
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
from ilc_topics.validation import to_array
from rclpy.serialization import serialize_message

from ilc_nodes.bag import BagWriter, mcap_path
from sim_plants.registry import get_setup


def trial_msg(k: int, r, u, y, sample_time: float, stamp: int = 0):
    from ilc_msgs.msg import Trial

    m = Trial()
    m.header.stamp.sec = stamp
    m.plant, m.trial, m.sample_time, m.feedforward_trial = "lag", k, sample_time, k
    m.reference, m.input, m.output = to_array(r), to_array(u), to_array(y)
    return m


def status_msg(k: int, r, y, update_seconds: float):
    from ilc_msgs.msg import LearningStatus

    e = r - y
    s = LearningStatus()
    s.plant, s.trial, s.law, s.state, s.message = "lag", k, "ptype", 0, f"trial {k}, \"quoted\", comma"
    s.error_rms, s.error_max = float(np.sqrt(np.mean(e * e))), float(np.max(np.abs(e)))
    s.nrmse, s.update_seconds = s.error_rms / float(np.max(np.abs(r))), update_seconds
    return s


@pytest.fixture(scope="module")
def lag_bag(tmp_path_factory):
    setup = get_setup("lag")
    r = setup.reference()
    law, truth = setup.make_law("ptype", r), setup.truth(r, seed=0)
    directory = tmp_path_factory.mktemp("log") / "bag"
    w = BagWriter(directory)
    cid = w.add_topic("/lag/trial", "ilc_msgs/msg/Trial")
    sid = w.add_topic("/lag/learning_status", "ilc_msgs/msg/LearningStatus")
    u = law.initial_input()
    for k in range(6):
        res = truth.run_trial(u)
        w.write(cid, serialize_message(trial_msg(k, r, res.input, res.output, setup.sample_time)), 10**9 * (k + 1))
        u = law.update(res.input, res.output)
        w.write(sid, serialize_message(status_msg(k, r, res.output, 1e-4 * (k + 1) / 3)), 10**9 * (k + 1) + 1)
    w.close()
    return directory


def rosbags_messages(directory) -> list[tuple[str, object]]:
    """(topic, message) of a bag read by the `rosbags` library (strict: needs summary and footer)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    out = []
    with Reader(pathlib.Path(directory)) as reader:
        types = {}
        for c in reader.connections:
            types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        store.register(types)
        for c, _, raw in reader.messages():
            out.append((c.topic, store.deserialize_cdr(raw, c.msgtype)))
    return out


def ilc(*args):
    p = subprocess.run([sys.executable, "-m", "ilc_nodes.cli.main", *args], capture_output=True, text=True,
                       timeout=60)
    return p.returncode, p.stdout, p.stderr


def test_log_info_json_matches_offline(lag_bag):
    from sim_plants.experiment import run_experiment

    code, out, err = ilc("log", "info", str(lag_bag), "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["complete"] and info["repair"] is None
    assert info["topics"] == [{"topic": "/lag/trial", "type": "ilc_msgs/msg/Trial", "count": 6},
                              {"topic": "/lag/learning_status", "type": "ilc_msgs/msg/LearningStatus", "count": 6}]
    assert info["plants"][0]["duplicates"] == {"count": 0, "trials": [], "differing": []}
    rows = info["plants"][0]["trials"]
    offline = run_experiment("lag", "ptype", 6, seed=0)["trials"]
    assert [r["nrmse"] for r in rows] == pytest.approx([o["nrmse"] for o in offline], rel=1e-12)
    code, out, _ = ilc("log", "info", str(lag_bag))
    assert code == 0 and "6 trials 0..5" in out


def read_csv(path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as fh:
        header, *rows = list(csv.reader(fh))
    return header, rows


def test_log_export_csv_every_cell_reads_back(lag_bag, tmp_path):
    """Every cell of the three files parses with float()/int() (no numpy reprs) and equals the
    bag's values as the `rosbags` library decodes them; the metrics equal a numpy recomputation."""
    code, out, err = ilc("log", "export", str(lag_bag), "--csv", str(tmp_path / "csv"))
    assert code == 0, err
    assert sorted(pathlib.Path(f).name for f in out.split()) == ["lag_learning_status.csv", "lag_trial_signals.csv",
                                                                 "lag_trial_trials.csv"]
    bag = rosbags_messages(lag_bag)
    trials = [m for t, m in bag if t == "/lag/trial"]
    status = [m for t, m in bag if t == "/lag/learning_status"]
    assert len(trials) == len(status) == 6

    header, rows = read_csv(tmp_path / "csv" / "lag_trial_signals.csv")
    assert header == ["trial", "k", "t", "reference", "input", "output"]
    expected = [(m.trial, k, k * m.sample_time, m.reference[k], m.input[k], m.output[k])
                for m in trials for k in range(len(m.reference))]
    assert len(rows) == len(expected) == 6 * 200
    for row, exp in zip(rows, expected):
        got = (int(row[0]), int(row[1]), *map(float, row[2:]))
        assert got == exp  # exact: a cell is the shortest text that reads back to the same float

    header, rows = read_csv(tmp_path / "csv" / "lag_trial_trials.csv")
    assert header == ["trial", "nrmse", "rms", "max_abs", "stale", "feedforward_trial"]
    assert len(rows) == 6
    for row, m in zip(rows, trials):
        e = m.reference - m.output
        rms = np.sqrt(np.mean(e**2))
        assert (int(row[0]), int(row[4]), int(row[5])) == (m.trial, int(m.stale), m.feedforward_trial)
        assert [float(x) for x in row[1:4]] == pytest.approx([rms / np.max(np.abs(m.reference)), rms,
                                                              np.max(np.abs(e))], rel=1e-12)

    header, rows = read_csv(tmp_path / "csv" / "lag_learning_status.csv")
    assert header == ["trial", "law", "nrmse", "error_rms", "error_max", "update_seconds", "state", "message"]
    assert [(int(r[0]), r[1], *map(float, r[2:6]), int(r[6]), r[7]) for r in rows] == [
        (s.trial, s.law, s.nrmse, s.error_rms, s.error_max, s.update_seconds, s.state, s.message) for s in status]


def test_log_plot_png(lag_bag, tmp_path):
    png = tmp_path / "plot.png"
    code, _, err = ilc("log", "plot", str(lag_bag), "-o", str(png), "--trials", "0,5")
    assert code == 0, err
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    import matplotlib.image

    img = matplotlib.image.imread(png)
    assert img.shape[0] > img.shape[1] > 500 and np.std(img) > 0.05  # a drawn, tall 4-panel figure


def test_log_errors_are_clear(tmp_path, lag_bag):
    code, _, err = ilc("log", "info", str(tmp_path / "missing"))
    assert code == 2 and "ilc:" in err
    code, _, err = ilc("log", "plot", str(lag_bag), "-o", str(tmp_path / "x.png"), "--trials", "99")
    assert code == 2 and "trial(s) [99] not in the log" in err


def test_log_commands_accept_the_demo_log_directory(tmp_path, lag_bag):
    """`ilc demo --log DIR` leaves DIR/bag/; DIR itself names the bag, two bags below it do not."""
    import shutil

    log = tmp_path / "demo_log"
    shutil.copytree(lag_bag, log / "bag")
    code, out, err = ilc("log", "info", str(log), "--json")
    assert code == 0, err
    assert json.loads(out)["plants"][0]["trials"]
    shutil.copytree(lag_bag, log / "bag2")
    code, _, err = ilc("log", "info", str(log))
    assert code == 2 and "holds several bags" in err


def test_log_info_shows_duplicate_trial_indices(tmp_path):
    """A redelivered copy (same bytes) and a restarted plant (trials 0, 1 again, other data) are
    counted and named; the rows keep the first copy of each index."""
    r = np.linspace(1.0, 2.0, 10)
    w = BagWriter(tmp_path / "bag")
    cid = w.add_topic("/lag/trial", "ilc_msgs/msg/Trial")
    first = [serialize_message(trial_msg(k, r, r, r * 0.1 * k, 1e-3, stamp=k)) for k in range(4)]
    restart = [serialize_message(trial_msg(k, r, r, r * 0.5, 1e-3, stamp=10 + k)) for k in range(2)]
    for t, data in enumerate(first + [first[3]] + restart):
        w.write(cid, data, 10**9 * (t + 1))
    w.close()
    code, out, err = ilc("log", "info", str(tmp_path / "bag"), "--json")
    assert code == 0, err
    [plant] = json.loads(out)["plants"]
    assert plant["duplicates"] == {"count": 3, "trials": [0, 1, 3], "differing": [0, 1]}
    assert [row["trial"] for row in plant["trials"]] == [0, 1, 2, 3]
    assert plant["trials"][1]["nrmse"] == pytest.approx(0.9 * np.sqrt(np.mean(r**2)) / 2.0, rel=1e-12)  # first copy
    code, out, _ = ilc("log", "info", str(tmp_path / "bag"))
    assert code == 0
    assert ("3 duplicate Trial message(s) for 3 trial index(es) 0..1, 3; rows show the first one; "
            "different data under 0..1 (a restarted plant?)") in out


def cut_footer(bag_dir) -> None:
    """Leave a bag as a killed logger does: the summary and footer missing (the end cut off)."""
    path = mcap_path(bag_dir)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])


def test_unfinalised_bag_info_names_the_repair_and_reindex_repairs_it(lag_bag, tmp_path):
    from rosbags.rosbag2 import ReaderError

    log = tmp_path / "demo_log"  # the layout `ilc demo --log DIR` leaves: DIR/bag/
    shutil.copytree(lag_bag, log / "bag")
    cut_footer(log / "bag")
    with pytest.raises(ReaderError):
        rosbags_messages(log / "bag")
    code, out, err = ilc("log", "info", str(log))
    assert code == 0, err
    hint = [ln for ln in out.splitlines() if "ilc log reindex" in ln]
    assert hint == [f"no footer (the logger was killed or is still writing); once no logger writes it, "
                    f"repair it with: ./ilc log reindex {log}"]
    code, out, _ = ilc("log", "info", str(log), "--json")
    info = json.loads(out)
    assert not info["complete"] and info["repair"] == f"./ilc log reindex {log}"
    assert info["message_count"] == 12  # every message is in a complete chunk

    code, out, err = ilc("log", "reindex", str(log), "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert not rep["was_complete"] and rep["message_count"] == 12
    assert rep["topics"] == {"/lag/trial": 6, "/lag/learning_status": 6}
    assert not (log / "metadata.yaml").exists()  # metadata.yaml is rewritten beside the .mcap, in DIR/bag
    assert [(t, m.trial) for t, m in rosbags_messages(log / "bag")] == [
        (t, m.trial) for t, m in rosbags_messages(lag_bag)]
    code, out, _ = ilc("log", "info", str(log / "bag"), "--json")
    info = json.loads(out)
    assert info["complete"] and info["repair"] is None


@pytest.mark.parametrize("action", [["info"], ["export", "--csv", "OUT"], ["plot", "-o", "OUT/x.png"], ["reindex"]])
def test_non_mcap_files_are_named_not_tracebacks(tmp_path, action):
    text = tmp_path / "notes.mcap"
    text.write_text("trial,nrmse\n0,0.5\n")
    bag_dir = tmp_path / "bag"  # a bag directory whose .mcap is something else
    bag_dir.mkdir()
    (bag_dir / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    shutil.copy(text, bag_dir / "bag_0.mcap")
    for path, file in ((text, text), (bag_dir, bag_dir / "bag_0.mcap")):
        args = [a.replace("OUT", str(tmp_path / "out")) for a in action]
        code, out, err = ilc("log", args[0], str(path), *args[1:])
        assert code == 2 and err == f"ilc: {file} is not an MCAP file (it starts with b'trial,nr', an MCAP file " \
                                     f"with b'\\x89MCAP0\\r\\n')\n", err
        assert file.read_text() == "trial,nrmse\n0,0.5\n"  # reindex did not overwrite it


@pytest.mark.parametrize("action", [["info"], ["info", "--json"], ["export", "--csv", "OUT"]])
def test_closed_stdout_exits_quietly(lag_bag, tmp_path, action):
    """`ilc log ... | head -1`: the reader has gone; no traceback, the status a shell reports for SIGPIPE."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # every write to stdout fails with EPIPE
    args = [a.replace("OUT", str(tmp_path / "csv")) for a in action]
    p = subprocess.run([sys.executable, "-m", "ilc_nodes.cli.main", "log", args[0], str(lag_bag), *args[1:]],
                       stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=60)
    os.close(write_end)
    assert (p.returncode, p.stderr) == (141, "")


def test_head_of_a_pipeline_sees_the_first_line(lag_bag):
    p = subprocess.run(f"{sys.executable} -m ilc_nodes.cli.main log info {lag_bag} | head -1", shell=True,
                       capture_output=True, text=True, timeout=60)
    assert (p.returncode, p.stdout, p.stderr) == (0, f"bag {lag_bag}  (complete)\n", "")


def test_reindex_of_a_lone_mcap_file_creates_no_metadata(lag_bag, tmp_path):
    from ilc_nodes.bag import read_bag

    lone = tmp_path / "lone" / "run.mcap"
    lone.parent.mkdir()
    shutil.copy(mcap_path(lag_bag), lone)
    cut_footer(lone)
    assert not read_bag(lone).complete
    code, out, err = ilc("log", "reindex", str(lone))
    assert code == 0, err
    assert out.startswith(f"rewrote {lone} with summary and footer: 12 messages; it was cut short")
    assert sorted(p.name for p in lone.parent.iterdir()) == ["run.mcap"]
    assert read_bag(lone).complete and len(read_bag(lone).messages) == 12
