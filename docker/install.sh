#!/usr/bin/env bash
# docker/install.sh: the install steps of the Docker image, in one script. docker/Dockerfile RUNs it
# with ILC_APT=1; tests/test_docker_install.py runs it outside Docker on a clean clone of the repository
# (steps 2, 3 and 5), so the image's install is tested without a Docker engine.
#
#   1. system packages (only with ILC_APT=1, as root in the image): CPython 3.11, compilers, the apt
#      ROS 2 command line tools (ros2cli, rosbag2 with MCAP);
#   2. the project venv, exactly as `make bootstrap`: requirements/<distro>.txt (the PyPI ROS 2 wheels
#      and requirements/common.txt: numpy 2, threadpoolctl, cvxpy, ...), CMake export paths fixed;
#   3. the colcon workspace, exactly as `make build`;
#   4. ilc_msgs once more against the apt ROS 2 (only when /opt/ros/<distro> exists), so that the apt
#      `ros2 service call` / `ros2 topic echo` know the suite's interfaces;
#   5. verify: every pinned requirement importable at its pinned version from the venv (numpy not the
#      system's), `pip check`, the interfaces import, one offline experiment runs.
#
# Environment: ROS_DISTRO (jazzy | kilted, default jazzy), ILC_VENV (default <repo>/.venv/<distro>),
# ILC_WS (default <repo>/ros2_ws/<distro>), ILC_APT (1 = run step 1), PYTHON (CPython 3.11 for step 2),
# ILC_STEPS (default "venv build msgs verify": steps 2-5).
set -euo pipefail
root="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")/.." && pwd)"
distro="${ROS_DISTRO:-jazzy}"
venv="${ILC_VENV:-$root/.venv/$distro}"
ws="${ILC_WS:-$root/ros2_ws/$distro}"
apt_ros="/opt/ros/$distro"
export PYTHON="${PYTHON:-python3.11}"

say() { echo "install: $*" >&2; }
fail() { echo "install: FAILED: $*" >&2; exit 1; }

system_packages() {
  say "1/5 system packages (CPython 3.11 from the deadsnakes archive, compilers, ros2cli, rosbag2 + MCAP)"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update
  apt-get install -y --no-install-recommends software-properties-common gpg-agent
  # Ubuntu 24.04 (the ros:jazzy base) ships CPython 3.12 only; the ROS 2 wheels on PyPI are for 3.11.
  add-apt-repository -y ppa:deadsnakes/ppa
  apt-get update
  apt-get install -y --no-install-recommends python3.11 python3.11-venv python3.11-dev \
    build-essential cmake git make \
    "ros-$distro-ros2cli" "ros-$distro-ros2run" "ros-$distro-ros2service" "ros-$distro-ros2topic" \
    "ros-$distro-ros2param" "ros-$distro-rosbag2" "ros-$distro-rosbag2-storage-mcap" \
    "ros-$distro-rmw-fastrtps-cpp" "ros-$distro-rosidl-default-generators" python3-colcon-common-extensions
  rm -rf /var/lib/apt/lists/*
}

project_venv() {
  say "2/5 venv $venv (tools/bootstrap_venv.sh, requirements/$distro.txt)"
  # make's own rules; VENV/WS on the command line point them at this venv and workspace.
  make -s -C "$root" bootstrap ROS_DISTRO="$distro" VENV="$venv" WS="$ws"
}

workspace() {
  say "3/5 colcon build into $ws"
  make -s -C "$root" build ROS_DISTRO="$distro" VENV="$venv" WS="$ws"
}

apt_interfaces() {
  [ -f "$apt_ros/setup.bash" ] || { say "4/5 skipped: no apt ROS 2 in $apt_ros"; return 0; }
  say "4/5 ilc_msgs for the apt ROS 2 command line (system Python, $apt_ros) into $ws/apt"
  # A clean environment: the apt ROS and its Python 3.12 only, never the venv's.
  env -i HOME="${HOME:-/root}" PATH=/usr/bin:/bin bash -c "
    set -eu; set +u; . '$apt_ros/setup.bash'; set -u
    cd '$root/ros2_ws' && colcon --log-base '$ws/apt/log' build --packages-select ilc_msgs \
      --build-base '$ws/apt/build' --install-base '$ws/apt/install' --event-handlers console_direct- \
      --cmake-args -DBUILD_TESTING=OFF"
}

verify() {
  say "5/5 verify the venv and the workspace"
  local py="$venv/bin/python"
  "$py" - "$root/requirements/$distro.txt" <<'EOF' || fail "the venv does not hold the pinned requirements (see above)"
import importlib.metadata as md
import pathlib
import re
import sys

req = pathlib.Path(sys.argv[1])
pins, files = {}, [req]
while files:
    f = files.pop()
    for line in f.read_text().splitlines():
        if line.startswith("-r"):
            files.append(f.parent / line[2:].strip())
        elif m := re.match(r"^([A-Za-z0-9._\[\],-]+)==(\S+)", line):
            pins[re.sub(r"\[.*\]", "", m[1])] = m[2]
bad = []
for name, want in sorted(pins.items()):
    try:
        have = md.version(name)
    except md.PackageNotFoundError:
        have = None
    if have != want:
        bad.append(f"{name}=={want} (found {have or 'nothing'})")
if bad:
    sys.exit("install: pinned requirements missing or at another version: " + ", ".join(bad))
import numpy  # noqa: E402
import threadpoolctl  # noqa: E402,F401

if numpy.__file__.startswith(("/usr/lib/", "/usr/local/lib/")):
    sys.exit(f"install: numpy {numpy.__version__} comes from the system ({numpy.__file__}), not the venv")
print(f"install: {len(pins)} pins ok, numpy {numpy.__version__} from {pathlib.Path(numpy.__file__).parent}")
EOF
  "$py" -m pip check --disable-pip-version-check >&2 || fail "pip check found broken requirements in $venv"
  (
    export ILC_VENV="$venv" ILC_WS="$ws" ILC_ROOT="$root"
    set +u; . "$root/tools/env.sh"; set -u
    python -c "import os, sys, ilc_msgs.srv, rclpy
if not os.path.realpath(ilc_msgs.srv.__file__).startswith(os.path.realpath(sys.argv[1])):
    sys.exit(f'install: ilc_msgs comes from {ilc_msgs.srv.__file__}, not from {sys.argv[1]}')" "$ws" \
      || fail "the interfaces of $ws do not import"
    python -m ilc_nodes.cli.main experiment lag --trials 2 --json >/dev/null \
      || fail "an offline experiment does not run"
  )
  say "done: venv $venv, workspace $ws"
}

if [ "${ILC_APT:-0}" = 1 ]; then system_packages; fi
for step in ${ILC_STEPS:-venv build msgs verify}; do
  case "$step" in
    venv) project_venv ;;
    build) workspace ;;
    msgs) apt_interfaces ;;
    verify) verify ;;
    *) fail "ILC_STEPS: unknown step '$step'; expected some of: venv build msgs verify" ;;
  esac
done
