#!/usr/bin/env bash
# Run the test suite: sets the workspace up (ros2_ws/setup.sh), then pytest. Without a test path,
# over every package's test/ folder and the cross-package tests in tests/; with one or more
# paths (files, folders, node ids), over those only. Options go to pytest either way, e.g.
#   bash ros2_ws/test.sh -k stress -x
#   bash ros2_ws/test.sh tests/ros/test_agent_host.py -q
# Isolation (own ROS domain, loopback UDP, no shared memory) and the check that nothing is left in
# /dev/shm or running come from the repository's conftest.py.
set -euo pipefail
WS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$WS/.." && pwd)"
bash "$WS/setup.sh"
# shellcheck disable=SC1091
source "$WS/activate.sh"
cd "$ROOT"
echo "[test] ruff check"
ruff check src tests benchmarks conftest.py
export HYPOTHESIS_PROFILE="${HYPOTHESIS_PROFILE:-ci}"  # bounded, derandomized property tests (tests/property)
# A test path is an argument that names an existing file or folder (before any "::node id").
paths=0
for arg in "$@"; do
  [[ "$arg" != -* && -e "${arg%%::*}" ]] && paths=$((paths + 1))
done
if ((paths == 0)); then
  mapfile -t PKG_TESTS < <(find src -mindepth 2 -maxdepth 2 -type d -name test | sort)
  set -- "${PKG_TESTS[@]}" tests "$@"
fi
# FORMATION_TEST_WORKERS=N: N pytest-xdist workers (default: 2 on a machine with 2 or more cores, else 1;
# 1 = serial), each in its own slice of ROS domains (conftest.py); the multi-process flights stay on
# one worker (conftest.FLIGHT_FILES, --dist loadgroup), so they never run beside each other.
CORES="$(nproc 2>/dev/null || echo 1)"
WORKERS="${FORMATION_TEST_WORKERS:-$((CORES >= 2 ? 2 : 1))}"
if [ "$WORKERS" -gt 1 ]; then
  set -- -n "$WORKERS" --dist loadgroup "$@"
fi
echo "[test] pytest $*"
exec python -m pytest -p no:cacheprovider --timeout=600 "$@"
