"""Pictures of the command line: `ilc experiment --law a,b --plot`, trial marks in `ilc log plot`."""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
from rclpy.serialization import serialize_message
from test_cli_log import status_msg, trial_msg

from ilc_nodes import logview
from ilc_nodes.bag import BagWriter

ILC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "ilc")


def ilc(*args):
    done = subprocess.run([ILC, *args], capture_output=True, text=True, timeout=300)
    return done.returncode, done.stdout, done.stderr


def png_ok(path, min_bytes=15_000) -> None:
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > min_bytes
    assert np.std(matplotlib.image.imread(path)) > 0.05  # something drawn


def test_experiment_several_laws_equal_single_runs_and_plot(tmp_path):
    png = tmp_path / "nrmse.png"
    code, out, err = ilc("experiment", "lti-nmp", "--law", "ililc,gradient", "--trials", "4", "--json",
                         "--plot", str(png))
    assert code == 0, err
    runs = json.loads(out)["runs"]
    assert [r["law"] for r in runs] == ["ililc", "gradient"]
    for run in runs:
        code, single, err = ilc("experiment", "lti-nmp", "--law", run["law"], "--trials", "4", "--json")
        assert [t["nrmse"] for t in json.loads(single)["trials"]] == [t["nrmse"] for t in run["trials"]]
    assert err == ""  # no progress lines when stderr is not a terminal
    png_ok(png)


def test_experiment_unknown_law_in_the_list_fails_before_running(tmp_path):
    code, out, err = ilc("experiment", "lag", "--law", "ptype,nope", "--trials", "2", "--plot", str(tmp_path / "x.png"))
    assert code == 2 and "law 'nope' is not available for plant 'lag'" in err and out == ""
    assert not (tmp_path / "x.png").exists()


def test_log_plot_marks_stale_held_and_diverging_trials(tmp_path):
    r = np.sin(np.linspace(0, np.pi, 50))
    bag = tmp_path / "bag"
    w = BagWriter(bag)
    cid = w.add_topic("/lag/trial", "ilc_msgs/msg/Trial")
    sid = w.add_topic("/lag/learning_status", "ilc_msgs/msg/LearningStatus")
    for k in range(8):
        y = r * (1 - 0.5 ** (k + 1))
        t = trial_msg(k, r, r, y, 1e-3)
        t.stale = k in (2, 3)
        w.write(cid, serialize_message(t), 10**9 * (k + 1))
        s = status_msg(k, r, y, 1e-4)
        s.state = {5: 3, 6: 2}.get(k, 0)  # STATE_HELD, STATE_DIVERGING
        w.write(sid, serialize_message(s), 10**9 * (k + 1) + 1)
    w.close()
    series = logview.trial_series("/lag/trial", logview.load(bag))
    assert series.marks == {"stale": [2, 3], "held": [5], "diverging": [6]}
    assert series.trials == list(range(8)) and np.all(np.diff(series.nrmse) < 0)
    png = tmp_path / "log.png"
    code, _, err = ilc("log", "plot", str(bag), "-o", str(png))
    assert code == 0, err
    png_ok(png)


def test_pulse_design_writes_the_waveform_csv_and_plot(tmp_path):
    import csv

    png, out = tmp_path / "pulse.png", tmp_path / "pulse.csv"
    code, stdout, err = ilc("pulse", "design", "--method", "fir", "--pulse-length", "48", "--json",
                            "--plot", str(png), "--output", str(out))
    assert code == 0, err
    design = json.loads(stdout)
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t_s", "u_V"] and len(rows) == 1 + len(design["waveform"])
    assert [float(r[1]) for r in rows[1:]] == design["waveform"]
    assert float(rows[2][0]) == design["sample_time"]
    png_ok(png)


def test_pulse_sweep_plot(tmp_path):
    png = tmp_path / "sweep.png"
    code, stdout, err = ilc("pulse", "sweep", "--method", "trapezoid", "--dod", "5e3:20e3:4", "--plot", str(png))
    assert code == 0, err
    png_ok(png)


def test_log_plot_of_a_murd_log_adds_the_path_and_contour_error(tmp_path):
    from sim_plants.murd.setup import default_path

    path = default_path()[::20]
    bag = tmp_path / "bag"
    w = BagWriter(bag)
    for i, axis in enumerate("xyz"):
        cid = w.add_topic(f"/murd/{axis}/trial", "ilc_msgs/msg/Trial")
        for k in range(3):
            m = trial_msg(k, path[:, i], path[:, i], path[:, i] + 1e-5 / (k + 1), 1e-3)
            m.plant = f"murd-{axis}"
            w.write(cid, serialize_message(m), 10**9 * (k + 1) + i)
    w.close()
    code, stdout, err = ilc("log", "plot", str(bag), "-o", str(tmp_path / "murd.png"), "--json")
    assert code == 0, err
    assert json.loads(stdout) == {"png": str(tmp_path / "murd.png"), "path_png": str(tmp_path / "murd_path.png")}
    png_ok(tmp_path / "murd_path.png")


def test_si_scale_chooses_the_prefix_that_fits_the_data():
    from ilc_nodes.plots import axis_label, si_scale

    assert si_scale(0.003, "m") == (1e3, "mm") and si_scale(1.2e-4, "m") == (1e6, "µm")
    assert si_scale(6.4, "s") == (1.0, "s") and si_scale(0.2, "s") == (1e3, "ms")
    assert si_scale(24.0, "V") == (1.0, "V") and si_scale(3e-12, "m^3") == (1.0, "m^3")
    assert axis_label("output", [0.0, -0.002, 0.001], "m") == (1e3, "output [mm]")
    assert axis_label("output", [1.0], "") == (1.0, "output")
