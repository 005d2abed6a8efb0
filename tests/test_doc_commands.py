"""Commands shown in README.md and docs/, run exactly as written, in order, in a scratch directory that
holds links to ./ilc and examples/ (so relative paths in the commands mean what they say).

A `./ilc run NODE ...` line starts a node that runs until stopped, as in a second shell: it is started in
the background, and stopped with SIGINT once a plant started that way has printed "trials done".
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


def run_lines(lines, cwd, env) -> list[str]:
    """Run each line with bash; `./ilc run` lines in the background (stopped once a plant is done)."""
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
        if background:
            stop_background(background)
            background = []
        done = subprocess.run(["bash", "-c", line], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stdout}\n{done.stderr}"
        outputs.append(done.stdout)
    if background:
        stop_background(background)
    return outputs


def stop_background(background) -> None:
    deadline = time.monotonic() + 120
    plants = [log for line, log, _ in background if " plant " in f" {line} " or "run plant" in line]
    while plants and not all("trials done" in log.read_text() for log in plants):
        assert time.monotonic() < deadline, "\n".join(log.read_text() for _, log, _ in background)
        assert all(p.poll() is None for _, _, p in background), "\n".join(log.read_text() for _, log, _ in background)
        time.sleep(0.2)
    for line, log, p in background:
        os.killpg(p.pid, signal.SIGINT)
        assert p.wait(20) == 0, f"{line}\n{log.read_text()}"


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
