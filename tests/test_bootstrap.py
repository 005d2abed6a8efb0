"""The bootstrap: CMake export rewrite and the failure message for a missing pinned wheel."""

import os
import pathlib
import subprocess
import sys
import sysconfig

import numpy

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import fix_cmake_exports  # noqa: E402

BUILD_MACHINE_EXPORT = (
    'set_target_properties(std_msgs::std_msgs__rosidl_generator_py PROPERTIES\n'
    '  INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp311-cp311/include/python3.11;'
    '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"\n)\n'
)


def test_export_paths_are_rewritten_to_this_python_and_numpy(tmp_path):
    export = tmp_path / "share" / "std_msgs" / "cmake" / "export_std_msgs__rosidl_generator_pyExport.cmake"
    export.parent.mkdir(parents=True)
    export.write_text(BUILD_MACHINE_EXPORT)
    assert fix_cmake_exports.rewrite(tmp_path) == 1
    text = export.read_text()
    assert "/opt/python" not in text
    assert f'"{sysconfig.get_paths()["include"]};{numpy.get_include()}"' in text
    assert fix_cmake_exports.rewrite(tmp_path) == 0  # idempotent


def test_the_project_venv_has_no_build_machine_paths_left():
    venv = pathlib.Path(os.environ["ILC_VENV"])
    leftovers = [p for p in venv.glob("share/*/cmake/*Export.cmake") if "/opt/python/" in p.read_text()]
    assert not leftovers


def test_bootstrap_names_a_pinned_wheel_that_cannot_be_installed(tmp_path):
    req = tmp_path / "requirements.txt"
    req.write_text("ros-no-such-wheel-for-ilc-tests==0.0.1\n")
    env = dict(os.environ, ILC_VENV=str(tmp_path / "venv"), ILC_REQUIREMENTS=str(req))
    out = subprocess.run(["bash", str(ROOT / "tools" / "bootstrap_venv.sh")], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode != 0
    assert "FAILED to install pinned wheel(s): ros-no-such-wheel-for-ilc-tests==0.0.1" in out.stderr
    assert not (tmp_path / "venv" / ".ilc-requirements.sha256").exists()


def test_switching_distribution_after_sourcing_env_uses_the_other_trees():
    script = ("export ROS_DISTRO=jazzy; . tools/env.sh; export ROS_DISTRO=kilted; . tools/env.sh; "
              "echo $ILC_VENV $ILC_WS; make -s -C . --eval 'show: ; @echo $$ILC_VENV' show")
    out = subprocess.run(["bash", "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=60)
    venv, ws, make_venv = out.stdout.split()[:3]
    assert venv.endswith("/.venv/kilted") and ws.endswith("/ros2_ws/kilted") and make_venv.endswith("/.venv/kilted")
