"""`ilc log info|export|plot` on a bag of real trials (lag plant + P-type law, written with BagWriter)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from ilc_topics.validation import to_array
from rclpy.serialization import serialize_message

from ilc_nodes.bag import BagWriter
from sim_plants.registry import get_setup


@pytest.fixture(scope="module")
def lag_bag(tmp_path_factory):
    from ilc_msgs.msg import Trial

    setup = get_setup("lag")
    r = setup.reference()
    law, truth = setup.make_law("ptype", r), setup.truth(r, seed=0)
    directory = tmp_path_factory.mktemp("log") / "bag"
    w = BagWriter(directory)
    cid = w.add_topic("/lag/trial", "ilc_msgs/msg/Trial")
    u = law.initial_input()
    for k in range(6):
        res = truth.run_trial(u)
        m = Trial()
        m.plant, m.trial, m.sample_time, m.feedforward_trial = "lag", k, setup.sample_time, k
        m.reference, m.input, m.output = to_array(r), to_array(res.input), to_array(res.output)
        w.write(cid, serialize_message(m), 10**9 * (k + 1))
        u = law.update(res.input, res.output)
    w.close()
    return directory


def ilc(*args):
    p = subprocess.run([sys.executable, "-m", "ilc_nodes.cli.main", *args], capture_output=True, text=True,
                       timeout=60)
    return p.returncode, p.stdout, p.stderr


def test_log_info_json_matches_offline(lag_bag):
    from sim_plants.experiment import run_experiment

    code, out, err = ilc("log", "info", str(lag_bag), "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["complete"] and info["topics"] == [{"topic": "/lag/trial", "type": "ilc_msgs/msg/Trial", "count": 6}]
    rows = info["plants"][0]["trials"]
    offline = run_experiment("lag", "ptype", 6, seed=0)["trials"]
    assert [r["nrmse"] for r in rows] == pytest.approx([o["nrmse"] for o in offline], rel=1e-12)
    code, out, _ = ilc("log", "info", str(lag_bag))
    assert code == 0 and "6 trials 0..5" in out


def test_log_export_csv(lag_bag, tmp_path):
    code, out, err = ilc("log", "export", str(lag_bag), "--csv", str(tmp_path / "csv"))
    assert code == 0, err
    with open(tmp_path / "csv" / "lag_trial_trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["trial"]) for r in rows] == list(range(6))
    with open(tmp_path / "csv" / "lag_trial_signals.csv") as fh:
        sig = list(csv.DictReader(fh))
    assert len(sig) == 6 * 200
    assert float(sig[201]["t"]) == pytest.approx(1e-3)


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
