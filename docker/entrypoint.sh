#!/usr/bin/env bash
# Entry point of the formation image: the workspace environment (system ROS 2 Jazzy, the venv,
# the built packages, `formation` on PATH), then the container's command.
set -e
# shellcheck disable=SC1091
source /formation/ros2_ws/activate.sh
exec "$@"
