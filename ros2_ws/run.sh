#!/usr/bin/env bash
# The main job: set the workspace up, then run the default scenario and print its report.
# Extra arguments replace the default job's arguments.
set -euo pipefail
WS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bash "$WS/setup.sh"
# shellcheck disable=SC1091
source "$WS/activate.sh"
cd "$WS/.."
if [ $# -gt 0 ]; then exec formation "$@"; fi
exec formation info
