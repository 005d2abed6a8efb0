#!/usr/bin/env bash
# Entry point of the image: the project environment (tools/env.sh: the venv and the colcon overlay), with
# docker/bin first on PATH so that `ros2` is docker/bin/ros2. Runs the container's command in it.
set -eo pipefail
root="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")/.." && pwd)"
. "$root/tools/env.sh"
export PATH="$root/docker/bin:$root:$PATH"
exec "$@"
