"""The device contract of docs/your_machine.md with real processes: a machine driver that knows only
the topics (tests/ros_support/vendor_driver.py: rclpy + ilc_msgs, no sim_plants, no ilc_core), a
learner built from a plant description file, and the trial logger recording it."""

from __future__ import annotations

import ast
import json
import pathlib
import signal
import sys

import numpy as np
import pytest

from ilc_core.reference import min_jerk
from ilc_nodes import logview
from ilc_nodes.graph import node_command, ros_args

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]
DRIVER = pathlib.Path(__file__).parent / "ros_support" / "vendor_driver.py"

# A third-order position axis: a 20 Hz, zeta = 0.5 closed loop behind a 100 Hz amplifier, DC gain 1 m/m.
WN, ZETA, WB, T = 2 * np.pi * 20.0, 0.5, 2 * np.pi * 100.0, 1e-3
NUM = [WN ** 2 * WB]
DEN = np.polymul([1.0, 2 * ZETA * WN, WN ** 2], [1.0, WB]).tolist()


def test_the_driver_imports_nothing_of_the_suite_but_messages():
    tree = ast.parse(DRIVER.read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert names & {"sim_plants", "ilc_core", "ilc_nodes", "ilc_topics"} == set(), names
    assert "ilc_msgs" in names


def write_axis(tmp_path) -> pathlib.Path:
    np.savetxt(tmp_path / "ref.csv", min_jerk(stroke=1e-3, samples=400, dwell=100), delimiter=",")
    (tmp_path / "axis.yaml").write_text(
        "name: axis1\nsample_time: 0.001\n"
        f"model: {{type: transfer_function, domain: continuous, num: {NUM}, den: {DEN}}}\n"
        "input_limits: [-0.01, 0.01]\nreference: {file: ref.csv}\nunits: {input: m, output: m}\n")
    return tmp_path / "axis.yaml"


def test_vendor_driver_learns_from_a_description_file_and_is_logged(procs, tmp_path):
    model = write_axis(tmp_path)

    def start(label, args):
        with open(tmp_path / f"{label}.log", "w") as log:
            return procs.start(args, stdout=log)

    logger = start("logger", node_command("trial_logger") + ros_args(params={"output": str(tmp_path / "bag"),
                                                                            "flush_period": 0.2}))
    learner = start("learner", node_command("learner") + ros_args("/axis1", {"model_file": str(model)}))
    truth = [1.1 * c for c in NUM]  # the machine's gain is 10 % above the model's
    driver = start("driver", [sys.executable, str(DRIVER), "--plant", "axis1", "--reference",
                              str(tmp_path / "ref.csv"), "--sample-time", str(T), "--num", *map(str, truth),
                              "--den", *map(str, DEN), "--trials", "20", "--noise", "1e-7",
                              "--limits", "-0.01", "0.01", *ros_args("/axis1")])
    assert driver.wait(150) == 0, (tmp_path / "driver.log").read_text()
    assert procs.stop(learner) == 0, (tmp_path / "learner.log").read_text()
    assert procs.stop(logger, signal.SIGTERM) == 0, (tmp_path / "logger.log").read_text()

    seen = [json.loads(line) for line in (tmp_path / "driver.log").read_text().splitlines() if line.startswith("{")]
    assert [s["trial"] for s in seen] == list(range(20))
    assert not any(s["stale"] for s in seen)
    assert seen[-1]["nrmse"] <= seen[0]["nrmse"] / 10, [s["nrmse"] for s in seen]
    # the logger recorded every trial of the driver, with the errors the driver saw
    info = logview.info(tmp_path / "bag")
    assert info["complete"]
    rows = info["plants"][0]["trials"]
    assert [r["trial"] for r in rows] == list(range(20))
    assert [r["nrmse"] for r in rows] == pytest.approx([s["nrmse"] for s in seen], rel=1e-9)
    assert "model axis1" in (tmp_path / "learner.log").read_text()
