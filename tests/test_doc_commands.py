"""Commands shown in README.md and docs/, run exactly as written, in order, in a scratch directory that
holds links to ./ilc and examples/ (so relative paths in the commands mean what they say).

A `./ilc run NODE ...` line starts a node that runs until stopped, as in a second shell: it is started in
the background. Before the next other line, background plants must have printed "trials done"; then the
plants and learners are stopped with SIGINT, other nodes (a pulse server a later line calls) keep running
until the end of the block. `make TARGET` lines (README's first block) are checked with `make -n TARGET`:
running `make test` inside the test suite would run the suite again. `ros2 ...` commands (full ROS 2
installs only) are checked against the nodes' declared parameters and the pulse request check.
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import signal
import subprocess
import time

import pytest

from ilc_core.description.schema import load_description

ROOT = pathlib.Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]


def sh_lines(path: pathlib.Path, heading: str | None = None) -> list[str]:
    """Command lines of the ```sh blocks of ``path`` (of the section ``## heading`` only, when given)."""
    text = path.read_text()
    if heading is not None:
        text = text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", text, re.S):
        lines += [line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    return lines


def scratch(tmp_path) -> pathlib.Path:
    (tmp_path / "ilc").symlink_to(ROOT / "ilc")
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    return tmp_path


PLANT_NODES = ("plant", "printhead", "ejet", "murd", "inkjet_channel")


def node_of(line: str) -> str:
    return line.split()[2]


def run_lines(lines, cwd, env) -> list[str]:
    """Run each line with bash; `./ilc run` lines in the background (see the module docstring)."""
    outputs, background = [], []
    for i, line in enumerate(lines):
        if line.startswith("./ilc run "):
            log = cwd / f"background_{i}.log"
            with open(log, "w") as out:
                background.append((line, log, subprocess.Popen(["bash", "-c", f"exec {line}"], cwd=cwd, env=env,
                                                               stdout=out, stderr=subprocess.STDOUT,
                                                               start_new_session=True)))
            outputs.append("")
            continue
        if any(node_of(x) in PLANT_NODES for x, _, _ in background):
            background = stop_background(background, ("learner", *PLANT_NODES))
        command = f"make -n {line.split(None, 1)[1]}" if line.startswith("make ") else line
        done = subprocess.run(["bash", "-c", command], cwd=cwd, env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stdout}\n{done.stderr}"
        outputs.append(done.stdout)
    stop_background(background)
    return outputs


def stop_background(background, nodes=None) -> list:
    """Wait for the background plants' trials, SIGINT the processes of ``nodes`` (all: None); the rest."""
    deadline = time.monotonic() + 120
    plants = [log for line, log, _ in background if node_of(line) in PLANT_NODES]
    while plants and not all("trials done" in log.read_text() for log in plants):
        assert time.monotonic() < deadline, "\n".join(log.read_text() for _, log, _ in background)
        time.sleep(0.2)
    rest = []
    for line, log, p in background:
        if nodes is not None and node_of(line) not in nodes:
            rest.append((line, log, p))
            continue
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
        assert p.wait(20) == 0, f"{line}\n{log.read_text()}"
    return rest


def test_readme_your_machine_commands_run_as_written(tmp_path, ros_env):
    cwd = scratch(tmp_path)
    outputs = run_lines(sh_lines(ROOT / "README.md", "Your machine"), cwd, ros_env)
    assert (cwd / "axis3_bode.png").stat().st_size > 10_000
    offline = json.loads(outputs[1])
    assert offline["trials"][-1]["nrmse"] < offline["trials"][0]["nrmse"] / 10
    limit = min(abs(x) for x in load_description(ROOT / "examples" / "axis3" / "axis.yaml").input_limits)
    assert all(row["max_abs_input"] <= limit for row in offline["trials"])
    assert (cwd / "logs" / "axis_run" / "bag" / "metadata.yaml").exists()
    assert "type: state_space" in (cwd / "identified.yaml").read_text()
    rows = [line.split() for line in outputs[4].splitlines() if re.match(r"\s*\d+\s", line)]
    assert len(rows) == 10 and float(rows[-1][1]) < float(rows[0][1]) / 10


def test_docs_your_machine_commands_run_as_written(tmp_path, ros_env):
    cwd = scratch(tmp_path)
    lines = sh_lines(ROOT / "docs" / "your_machine.md")
    assert any(line.startswith("./ilc run learner") for line in lines)
    outputs = run_lines(lines, cwd, ros_env)
    learner = [i for i, x in enumerate(lines) if x.startswith("./ilc run learner")][0]
    plant = [i for i, x in enumerate(lines) if x.startswith("./ilc run plant")][0]
    assert "learner: model axis3" in (cwd / f"background_{learner}.log").read_text()
    plant_log = (cwd / f"background_{plant}.log").read_text()
    assert "10 trials done" in plant_log and "stale" not in plant_log, plant_log
    assert json.loads(outputs[-1])["vaf_percent"] > 90


def test_docs_list_every_option_of_every_file_law():
    from ilc_core.description.laws import LAW_OPTIONS

    text = (ROOT / "docs" / "your_machine.md").read_text()
    section = text.split("## Laws on a file model\n", 1)[1].split("\n## ", 1)[0]
    documented = set(re.findall(r"^\| `([a-z-]+)` \| `([a-z_0-9]+)` \|", section, re.M))
    assert documented == {(law, key) for law, opts in LAW_OPTIONS.items() for key in opts}


def test_readme_first_block_names_real_make_targets(tmp_path, ros_env):
    lines = sh_lines(ROOT / "README.md")[:2]
    assert lines == ["make demo", "make test"]
    for line in lines:
        done = subprocess.run(["make", "-n", line.split()[1]], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert done.returncode == 0 and done.stdout.strip(), line


@pytest.mark.timeout(900)
def test_readme_usage_commands_run_as_written(tmp_path, ros_env):
    cwd = scratch(tmp_path)
    lines = sh_lines(ROOT / "README.md", "Usage")
    outputs = run_lines(lines, cwd, ros_env)
    by_line = dict(zip(lines, outputs))
    printhead = json.loads(by_line[next(x for x in lines if x.startswith("./ilc experiment printhead"))])
    assert printhead["trials"][-1]["nrmse"] < printhead["trials"][0]["nrmse"] / 10
    request = json.loads(by_line[next(x for x in lines if x.startswith("./ilc pulse request"))])
    assert request["success"] and request["waveform"]
    plant = next(i for i, x in enumerate(lines) if x.startswith("./ilc run printhead"))
    assert "10 trials done" in (cwd / f"background_{plant}.log").read_text()
    assert (cwd / "run1.png").stat().st_size > 20_000 and list((cwd / "out").glob("*.csv"))


def inline_ros2_commands(path) -> list[str]:
    return [c for c in re.findall(r"`(ros2 [^`]+)`", path.read_text())]


def test_readme_ros2_commands_match_the_nodes_and_the_service():
    """The `ros2` commands need a full ROS 2 install: their executables and -p names are the nodes' own,
    and the service-call request passes the pulse server's request check."""
    import shlex

    import yaml
    from test_docker_install import check_ros2_run

    from ilc_core.pulse.request import PulseRequest, check_sizes, resolve

    commands = inline_ros2_commands(ROOT / "README.md")
    runs = [shlex.split(c) for c in commands if c.startswith("ros2 run ")]
    calls = [shlex.split(c) for c in commands if c.startswith("ros2 service call ")]
    assert runs and calls
    for words in runs:
        check_ros2_run(words)
    for words in calls:
        assert words[3:5] == ["/design_pulse", "ilc_msgs/srv/DesignPulse"], words
        request = PulseRequest(**yaml.safe_load(words[5]))  # an unknown field is a TypeError
        check_sizes(request)
        resolve(request)  # raises PulseRequestError for a request the server refuses
