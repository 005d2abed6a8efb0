"""The layout promises of DESIGN.md: dependency direction, executables, interfaces."""

import ast
import os
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def imported_modules(package_dir: pathlib.Path) -> set[str]:
    names = set()
    for path in package_dir.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
    return names


def test_ilc_core_never_imports_rclpy_or_upper_layers():
    names = imported_modules(SRC / "ilc_core" / "ilc_core")
    assert not names & {"rclpy", "ilc_msgs", "sim_plants", "ilc_nodes", "rosidl_runtime_py"}, names


def test_sim_plants_models_do_not_import_ilc_nodes():
    assert "ilc_nodes" not in imported_modules(SRC / "sim_plants" / "sim_plants")


def test_importing_all_of_ilc_core_loads_no_rclpy():
    code = ("import pkgutil, importlib, sys, ilc_core\n"
            "for m in pkgutil.walk_packages(ilc_core.__path__, 'ilc_core.'):\n"
            "    importlib.import_module(m.name)\n"
            "print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def console_scripts(pkg: str) -> set[str]:
    text = (SRC / pkg / "setup.py").read_text()
    return set(re.findall(r'"([a-z_]+) = [a-z_.]+:[a-z_]+"', text))


def test_every_documented_executable_is_installed():
    docs = (ROOT / "README.md").read_text() + (ROOT / "docker" / "README.md").read_text()
    named = set(re.findall(r"ros2 run ([a-z_]+) ([a-z_]+)", docs))  # not placeholders (PACKAGE EXECUTABLE)
    assert named, "the docs name no `ros2 run` executables"
    for pkg, exe in named:
        assert exe in console_scripts(pkg), f"ros2 run {pkg} {exe} is documented but not in setup.py"
        install = pathlib.Path(os.environ["ILC_WS"]) / "install"
        assert (install / pkg / "lib" / pkg / exe).exists(), f"{pkg}/{exe} not installed in {install}"


def test_packages_are_format_3_with_resource_markers():
    for pkg in ("ilc_msgs", "ilc_core", "ilc_topics", "sim_plants", "ilc_nodes"):
        assert '<package format="3">' in (SRC / pkg / "package.xml").read_text()
    for pkg in ("ilc_core", "ilc_topics", "sim_plants", "ilc_nodes"):
        assert (SRC / pkg / "resource" / pkg).exists()
        assert f"$base/lib/{pkg}" in (SRC / pkg / "setup.cfg").read_text()


def test_interfaces_import_and_every_field_is_commented():
    from ilc_msgs.msg import Feedforward, LearningStatus, Trial
    from ilc_msgs.srv import DesignPulse

    assert {"reference", "input", "output", "stale", "feedforward_trial"} <= set(Trial.get_fields_and_field_types())
    assert "input" in Feedforward.get_fields_and_field_types()
    assert LearningStatus.STATE_HELD == 3
    assert "gamma_upper" in DesignPulse.Response.get_fields_and_field_types()
    for path in (SRC / "ilc_msgs").glob("*/*.[ms][rs][gv]"):
        for line in path.read_text().splitlines():
            if line.strip() and not line.startswith("#") and line.strip() != "---":
                assert "#" in line, f"{path.name}: field without a comment: {line!r}"


def test_environment_keeps_discovery_on_localhost():
    env = dict(os.environ)
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    out = subprocess.run(["bash", "-c", f". {ROOT}/tools/env.sh && echo $ROS_AUTOMATIC_DISCOVERY_RANGE"],
                         capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "LOCALHOST"
    for f in (ROOT / ".ci" / "run", ROOT / "Makefile"):
        assert "ROS_AUTOMATIC_DISCOVERY_RANGE" in f.read_text()


def test_a_learner_on_a_description_file_never_loads_the_simulators():
    code = ("import sys\n"
            "from ilc_nodes.learning import LearnerCore, load_problem\n"
            f"core = LearnerCore(load_problem(model_file='{ROOT}/examples/axis3/axis.yaml'))\n"
            "print(core.model, core.law_name, 'sim_plants' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["axis3", "norm-optimal", "False"]
