#!/usr/bin/env bash
# Run the whole test suite: sets the workspace up (ros2_ws/setup.sh), then pytest over every
# package's test/ folder and the cross-package tests in tests/. Extra arguments go to pytest,
# e.g. `bash ros2_ws/test.sh -k stress -x`.
set -euo pipefail
WS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$WS/.." && pwd)"
bash "$WS/setup.sh"
# shellcheck disable=SC1091
source "$WS/activate.sh"
cd "$ROOT"
echo "[test] ruff check"
ruff check src tests benchmarks
# One ROS domain per run; loopback discovery; UDP only (no shared memory left by killed processes).
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$((1 + $$ % 100))}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export FASTDDS_BUILTIN_TRANSPORTS=UDPv4
echo "[test] pytest (ROS_DOMAIN_ID=$ROS_DOMAIN_ID)"
mapfile -t PKG_TESTS < <(find src -mindepth 2 -maxdepth 2 -type d -name test | sort)
export HYPOTHESIS_PROFILE="${HYPOTHESIS_PROFILE:-ci}"  # bounded, derandomized property tests (tests/property)
exec python -m pytest -p no:cacheprovider --timeout=600 "${PKG_TESTS[@]}" tests "$@"
