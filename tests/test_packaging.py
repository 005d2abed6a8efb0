"""ROS packaging: package.xml declares what each package imports, and `colcon test` runs the package tests."""

from __future__ import annotations

import ast
import pathlib
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("ilc_core", "sim_plants", "ilc_nodes", "ilc_topics")
# import name -> rosdep key (or workspace / ROS package name)
ROSDEP = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
          "matplotlib": "python3-matplotlib", "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces",
          "std_srvs": "std_srvs", "ilc_msgs": "ilc_msgs", "ilc_core": "ilc_core", "sim_plants": "sim_plants",
          "ilc_topics": "ilc_topics", "ament_index_python": "ament_index_python", "launch": "launch",
          "launch_ros": "launch_ros"}
# import name -> pip distribution (no rosdep key), as listed in the package.xml's pip comment
PIP = {"casadi": "casadi", "cvxpy": "cvxpy", "clarabel": "clarabel", "threadpoolctl": "threadpoolctl", "mcap": "mcap",
       "zstandard": "zstandard", "lz4": "lz4", "foxglove": "foxglove-sdk", "dask": "dask", "distributed": "distributed"}


def third_party_imports(package: str) -> set[str]:
    names = set()
    for path in (ROOT / "src" / package).rglob("*.py"):
        if "/test/" in str(path) or path.name == "setup.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "__future__" and n != package}


def declared(package: str) -> tuple[set[str], set[str]]:
    text = (ROOT / "src" / package / "package.xml").read_text()
    tree = ET.fromstring(text)
    keys = {e.text for tag in ("depend", "exec_depend") for e in tree.iter(tag)}
    pip = set(" ".join(re.findall(r"<!-- pip: ([^>]*?) -->", text)).split())
    return keys, pip


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_every_import(package):
    keys, pip = declared(package)
    for name in sorted(third_party_imports(package)):
        if name in PIP:
            assert PIP[name] in pip, f"{package} imports {name}: list {PIP[name]} in package.xml's pip comment"
        else:
            assert name in ROSDEP, f"{package} imports {name}: give it a rosdep key in this test and package.xml"
            assert ROSDEP[name] in keys, f"{package} imports {name}: <exec_depend>{ROSDEP[name]}</exec_depend>"
    pinned = {line.split("==")[0].lower() for line in (ROOT / "requirements" / "common.txt").read_text().splitlines()
              if "==" in line}
    assert {p.lower() for p in pip} <= pinned, "every pip dependency is pinned in requirements/common.txt"


def sh_lines(path: pathlib.Path) -> list[str]:
    return [line for block in re.findall(r"```sh\n(.*?)```", path.read_text(), re.S)
            for line in block.splitlines() if line.strip() and not line.startswith("#")]


@pytest.mark.timeout(400)
def test_install_doc_commands_build_and_colcon_test_the_packages():
    """docs/install.md's commands, exactly as written: colcon test runs every package's test/ folder."""
    lines = sh_lines(ROOT / "docs" / "install.md")
    assert lines == ["make build", "make colcon-test"]
    for line in lines:
        done = subprocess.run(["bash", "-c", line], cwd=ROOT, capture_output=True, text=True, timeout=380)
        assert done.returncode == 0, line + "\n" + done.stdout[-2000:] + done.stderr[-2000:]
    summary = re.search(r"Summary: (\d+) tests, (\d+) errors, (\d+) failures", done.stdout)
    assert summary and int(summary.group(1)) >= 4 * 2 and summary.group(2) == summary.group(3) == "0"
    for package in PACKAGES:
        assert (ROOT / "src" / package / "test").is_dir()


def test_install_doc_pins_are_the_requirements_pins():
    text = (ROOT / "docs" / "install.md").read_text()
    shown = dict(re.findall(r"([A-Za-z0-9_.-]+)==([0-9][^ \n\\]*)", text))
    pins = dict(line.split("==") for line in (ROOT / "requirements" / "common.txt").read_text().splitlines()
                if "==" in line)
    assert shown and all(pins.get(name) == version for name, version in shown.items()), shown
    listed = set(shown)
    for package in PACKAGES:
        assert declared(package)[1] <= listed, f"docs/install.md's pip line lacks a pip dependency of {package}"
