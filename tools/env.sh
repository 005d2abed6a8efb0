# Environment of ilc-ros: sourced by ./ilc, the Makefile recipes, the tests and CI.
# Usage: . tools/env.sh   (from the repository root or with ILC_ROOT set)
# ROS_DISTRO selects the ROS 2 distribution: jazzy (default, LTS) or kilted. Each has its own
# venv (.venv/<distro>) and colcon trees (ros2_ws/<distro>/{build,install,log}), so switching
# never mixes them.
ILC_ROOT="${ILC_ROOT:-$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)}"
case "${ROS_DISTRO:-jazzy}" in
  jazzy|kilted) ROS_DISTRO="${ROS_DISTRO:-jazzy}" ;;
  *) echo "ilc-ros: ROS_DISTRO=$ROS_DISTRO is not supported; set ROS_DISTRO=jazzy (default) or kilted" >&2
     return 1 2>/dev/null || exit 1 ;;
esac
# A venv / workspace exported for another distribution (an earlier env.sh) is not this one's.
if [ -n "${ILC_ENV_DISTRO:-}" ] && [ "$ILC_ENV_DISTRO" != "$ROS_DISTRO" ]; then
  unset ILC_VENV ILC_WS
fi
ILC_VENV="${ILC_VENV:-$ILC_ROOT/.venv/$ROS_DISTRO}"
ILC_WS="${ILC_WS:-$ILC_ROOT/ros2_ws/$ROS_DISTRO}"
ILC_ENV_DISTRO="$ROS_DISTRO"
export ILC_ROOT ILC_VENV ILC_WS ROS_DISTRO ILC_ENV_DISTRO
export VIRTUAL_ENV="$ILC_VENV"
export PATH="$ILC_VENV/bin:$PATH"
# The ROS wheels install their share/ and lib/ into the venv prefix.
export AMENT_PREFIX_PATH="$ILC_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$ILC_VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# DDS discovery stays on this machine unless the user asks otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export PYTHONUNBUFFERED=1
# Workspace overlay (colcon's own setup script), once it has been built.
if [ -f "$ILC_WS/install/setup.sh" ]; then
  _ilc_nounset=$(set +o | grep nounset); set +u
  COLCON_CURRENT_PREFIX="$ILC_WS/install" . "$ILC_WS/install/setup.sh"
  eval "$_ilc_nounset"; unset _ilc_nounset
fi
