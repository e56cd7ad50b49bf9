#!/usr/bin/env bash
# Run a command in the weld stack's environment: the project venv (ROS 2 Jazzy wheels) and the
# colcon workspace, as `source ros2_ws/install/setup.bash` would set it, so nothing needs to be
# sourced by hand.  Usage: tools/env.sh [--no-workspace] COMMAND [ARG...]
set -e
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="$root/.venv"
if [ ! -x "$venv/bin/python" ]; then
  echo "env.sh: $venv does not exist; run 'make setup' first" >&2
  exit 2
fi
# shellcheck disable=SC1091
source "$venv/bin/activate"
# The wheels install every ROS package into the venv prefix: it is the underlay.
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [ "$1" = "--no-workspace" ]; then
  shift
elif [ -f "$root/ros2_ws/install/setup.bash" ]; then
  # colcon's setup scripts read unset variables; relax -u-style checks while sourcing.
  set +e
  # shellcheck disable=SC1091
  source "$root/ros2_ws/install/setup.bash"
  set -e
  # Each package's executables (nodes and command-line tools such as weld-seam), as `ros2 run`
  # would find them.
  for bin_dir in "$root"/ros2_ws/install/*/lib/*/; do
    case "$bin_dir" in */python3*) continue ;; esac
    PATH="$bin_dir:$PATH"
  done
  export PATH
fi
export PYTHONUNBUFFERED=1
exec "$@"
