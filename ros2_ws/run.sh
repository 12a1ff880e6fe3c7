#!/usr/bin/env bash
# The main job: set the workspace up, then fly the default scenario (scenarios/phase3.yaml) as
# separate ROS 2 processes in lockstep and print its metrics table (outputs in
# runs/phase3-proposed-lockstep/: metrics.json, trajectory.npz, figures).
# Extra arguments replace the default job's arguments.
set -euo pipefail
WS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bash "$WS/setup.sh"
# shellcheck disable=SC1091
source "$WS/activate.sh"
cd "$WS/.."
if [ $# -gt 0 ]; then exec formation "$@"; fi
exec formation launch scenarios/phase3.yaml --mode lockstep
