# Environment of ilc-ros: sourced by ./ilc, the Makefile recipes, the tests and CI.
# Usage: . tools/env.sh   (from the repository root or with ILC_ROOT set)
ILC_ROOT="${ILC_ROOT:-$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)}"
ILC_VENV="${ILC_VENV:-$ILC_ROOT/.venv}"
export ILC_ROOT ILC_VENV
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
if [ -f "$ILC_ROOT/ros2_ws/install/setup.sh" ]; then
  _ilc_nounset=$(set +o | grep nounset); set +u
  COLCON_CURRENT_PREFIX="$ILC_ROOT/ros2_ws/install" . "$ILC_ROOT/ros2_ws/install/setup.sh"
  eval "$_ilc_nounset"; unset _ilc_nounset
fi
