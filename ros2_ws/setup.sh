#!/usr/bin/env bash
# One-command setup of the formation workspace on a fresh machine (idempotent).
#
#   bash ros2_ws/setup.sh          # install what is missing, build what changed
#   source ros2_ws/activate.sh     # then: rclpy, formation_msgs and `formation` are available
#
# Steps (each prints "[setup] <step>" and fails with what to do):
#   1. prerequisites: Python 3.11, a C compiler, cmake, make
#   2. Python environment ros2_ws/venv: the ROS 2 Jazzy wheels from PyPI plus the runtime
#      dependencies, pinned in ros2_ws/requirements.txt. If a system ROS 2 Jazzy is sourced
#      (ROS_DISTRO=jazzy, e.g. /opt/ros/jazzy/setup.bash), the venv sees its packages and only the
#      non-ROS dependencies are installed.
#   3. repair the wheels' CMake exports, which name the wheel builder's /opt/python/cp311-cp311
#      include dirs, so they point at this interpreter's Python and numpy headers (only files
#      inside ros2_ws/venv are touched)
#   4. colcon build of src/ into ros2_ws/{build,install,log}
#   5. write ros2_ws/activate.sh
#   6. load the compiled control law, compiling it once if numba's cache is stale (warm_kernels.py)
# A second run with nothing changed skips 2-4 by content stamps and takes a few seconds (step 6 then only loads numba's cache).
# Environment: FORMATION_PYTHON (interpreter to use), FORMATION_FORCE_BUILD=1 (rebuild anyway).
set -euo pipefail

WS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$WS/.." && pwd)"
VENV="$WS/venv"
REQ="$WS/requirements.txt"

step() { printf '[setup] %s\n' "$*"; }
die() {
    printf '[setup] ERROR in step "%s": %s\n' "$CURRENT_STEP" "$1" >&2
    [ $# -ge 2 ] && printf '[setup]   what to do: %s\n' "$2" >&2
    exit 1
}
CURRENT_STEP="prerequisites"
trap 'die "command failed (line $LINENO): $BASH_COMMAND" "read the output above; rerun bash ros2_ws/setup.sh after fixing it"' ERR

# ---------------------------------------------------------------- 1. prerequisites
step "1/6 checking prerequisites"
SYSTEM_ROS=0
if [ "${ROS_DISTRO:-}" = "jazzy" ] && [ -n "${AMENT_PREFIX_PATH:-}" ]; then
    SYSTEM_ROS=1
    step "    using the sourced system ROS 2 Jazzy (${AMENT_PREFIX_PATH%%:*})"
elif [ -n "${ROS_DISTRO:-}" ]; then
    die "a ROS 2 distribution '${ROS_DISTRO}' is sourced, but this stack targets Jazzy" \
        "open a shell without it (or source /opt/ros/jazzy/setup.bash) and rerun"
fi

PY="${FORMATION_PYTHON:-}"
if [ -z "$PY" ]; then
    if [ "$SYSTEM_ROS" = 1 ]; then
        PY="$(command -v python3 || true)"
    else
        PY="$(command -v python3.11 || true)"
    fi
fi
[ -n "$PY" ] || die "no Python 3.11 interpreter found (python3.11 not on PATH)" \
    "install Python 3.11 (the ROS 2 Jazzy wheels exist for 3.11 only), or set FORMATION_PYTHON=/path/to/python3.11"
PYVER="$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
if [ "$SYSTEM_ROS" = 0 ] && [ "$PYVER" != "3.11" ]; then
    die "$PY is Python $PYVER; the ROS 2 Jazzy wheels exist for Python 3.11 only" \
        "install Python 3.11 or set FORMATION_PYTHON=/path/to/python3.11"
fi
"$PY" -c 'import venv, ensurepip' 2>/dev/null || die "$PY lacks the venv/ensurepip modules" \
    "install the interpreter's venv support (Debian: apt-get install python3.11-venv)"
"$PY" -c 'import sysconfig, os, sys; sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")) else 1)' \
    || die "the Python headers (Python.h) of $PY are missing; building formation_msgs needs them" \
        "install them (Debian: apt-get install python3.11-dev)"
command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 || die "no C compiler (cc/gcc) found; the message packages are compiled" \
    "install one (Debian: apt-get install build-essential)"
command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 || die "no C++ compiler (c++/g++) found; the message type supports are C++" \
    "install one (Debian: apt-get install g++)"
command -v make >/dev/null 2>&1 || die "make not found" "install it (Debian: apt-get install make)"
NEED_CMAKE_WHEEL=0
if ! command -v cmake >/dev/null 2>&1; then
    NEED_CMAKE_WHEEL=1
    step "    no system cmake: the cmake wheel from PyPI will be installed into the venv"
fi

# ---------------------------------------------------------------- 2. python environment
CURRENT_STEP="python environment"
step "2/6 python environment ($VENV)"
if [ "$SYSTEM_ROS" = 1 ]; then
    REQ_EFFECTIVE="$(sed '/--- ros-wheels begin ---/,/--- ros-wheels end ---/d' "$REQ")"
    VENV_ARGS=(--system-site-packages)
else
    REQ_EFFECTIVE="$(cat "$REQ")"
    VENV_ARGS=()
fi
if [ "$NEED_CMAKE_WHEEL" = 1 ]; then REQ_EFFECTIVE="$REQ_EFFECTIVE"$'\n'"cmake==3.31.6"; fi
REQ_STAMP="$(printf '%s\n%s\n%s\n' "$REQ_EFFECTIVE" "$SYSTEM_ROS" "$("$PY" -c 'import sys; print(sys.version)')" | sha256sum | cut -d' ' -f1)"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$WS/.stamp-venv" 2>/dev/null || true)" != "$REQ_STAMP" ]; then
    if [ ! -x "$VENV/bin/python" ]; then
        "$PY" -m venv "${VENV_ARGS[@]}" "$VENV" || die "could not create $VENV" "check disk space and write permission"
    fi
    printf '%s\n' "$REQ_EFFECTIVE" > "$WS/.requirements-effective.txt"
    "$VENV/bin/python" -m pip install --disable-pip-version-check -q --upgrade pip >/dev/null 2>&1 || true
    # pip resolves the ros-jazzy-* names; an unpinned ros-rclpy would resolve to the Kilted build.
    if ! "$VENV/bin/python" -m pip install --disable-pip-version-check -q -r "$WS/.requirements-effective.txt" 2> "$WS/.pip-errors.log"; then
        grep -v '^WARNING: Location' "$WS/.pip-errors.log" >&2 || true
        die "pip could not install ros2_ws/requirements.txt" "check that PyPI is reachable; the errors are above"
    fi
    echo "$REQ_STAMP" > "$WS/.stamp-venv"
    rm -f "$WS/.stamp-build"
else
    step "    up to date"
fi

# ---------------------------------------------------------------- 3. repair the wheels' CMake exports
CURRENT_STEP="repair CMake exports"
step "3/6 repairing CMake exports of the ROS wheels"
if [ "$SYSTEM_ROS" = 0 ]; then
    PY_INC="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
    NP_INC="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')"
    VENV_SITE="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
    mapfile -t BAD < <(grep -rlI --include='*.cmake' '/opt/python/cp311-cp311' "$VENV/share" "$VENV/lib" 2>/dev/null || true)
    for f in "${BAD[@]}"; do
        sed -i \
            -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#${NP_INC}#g" \
            -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages#${VENV_SITE}#g" \
            -e "s#/opt/python/cp311-cp311/include/python3.11#${PY_INC}#g" \
            -e "s#/opt/python/cp311-cp311#${VENV}#g" "$f"
    done
    step "    rewrote ${#BAD[@]} file(s)"
else
    step "    system ROS: nothing to repair"
fi

# ---------------------------------------------------------------- 4. colcon build
CURRENT_STEP="colcon build"
step "4/6 building src/ with colcon"
# shellcheck disable=SC1091
source "$VENV/bin/activate"
if [ "$SYSTEM_ROS" = 0 ]; then
    export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
    export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
    export LD_LIBRARY_PATH="$VENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
fi
SRC_STAMP="$(cd "$ROOT" && find src -type f ! -path '*/__pycache__/*' ! -name '*.pyc' -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [ "${FORMATION_FORCE_BUILD:-0}" = 1 ] || [ ! -f "$WS/install/setup.bash" ] || [ "$(cat "$WS/.stamp-build" 2>/dev/null || true)" != "$SRC_STAMP" ]; then
    (cd "$WS" && colcon --log-base "$WS/log" build \
        --base-paths "$ROOT/src" --build-base "$WS/build" --install-base "$WS/install" \
        --symlink-install --event-handlers console_direct- summary+ \
        --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF \
        > "$WS/.colcon-build.log" 2>&1) || {
        tail -60 "$WS/.colcon-build.log" >&2
        die "colcon build failed (full log: ros2_ws/.colcon-build.log, ros2_ws/log/latest_build)" \
            "fix the package named above; FORMATION_FORCE_BUILD=1 bash ros2_ws/setup.sh rebuilds"
    }
    grep -E '^Summary' "$WS/.colcon-build.log" | sed 's/^/[setup]     /' || true
    echo "$SRC_STAMP" > "$WS/.stamp-build"
else
    step "    up to date"
fi

# ---------------------------------------------------------------- 5. activation file
CURRENT_STEP="activation file"
step "5/6 writing ros2_ws/activate.sh"
{
    echo "# Generated by ros2_ws/setup.sh: source it to get rclpy, the built packages and \`formation\`."
    echo "# The ROS setup files are not nounset-safe: relax 'set -u' while sourcing them."
    echo "case \$- in *u*) _formation_nounset=1; set +u ;; *) _formation_nounset= ;; esac"
    if [ "$SYSTEM_ROS" = 1 ]; then
        echo "source /opt/ros/jazzy/setup.bash"
    fi
    echo "source \"$VENV/bin/activate\""
    if [ "$SYSTEM_ROS" = 0 ]; then
        echo "export AMENT_PREFIX_PATH=\"$VENV\${AMENT_PREFIX_PATH:+:\$AMENT_PREFIX_PATH}\""
        echo "export CMAKE_PREFIX_PATH=\"$VENV\${CMAKE_PREFIX_PATH:+:\$CMAKE_PREFIX_PATH}\""
        echo "# non-Python tools (fast-discovery-server, ...) need the wheels' libraries by hand"
        echo "export LD_LIBRARY_PATH=\"$VENV/lib\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}\""
    fi
    echo "source \"$WS/install/local_setup.bash\""
    echo "export RMW_IMPLEMENTATION=\"\${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}\""
    echo "export FORMATION_ROOT=\"$ROOT\""
    echo "[ -n \"\$_formation_nounset\" ] && set -u; unset _formation_nounset"
} > "$WS/activate.sh"
# The console script colcon generates finds its package through the activated environment only
# (run directly it died with a PackageNotFoundError traceback): replace it by one that activates
# the workspace itself.
if [ -f "$WS/install/formation_bringup/bin/formation" ]; then
    {
        echo "#!/usr/bin/env bash"
        echo "# Generated by ros2_ws/setup.sh: \`formation\` of this workspace, with or without activation."
        echo "if [ ! -f \"$WS/activate.sh\" ]; then"
        echo "    echo \"formation: $WS/activate.sh is missing: run bash $WS/setup.sh first\" >&2; exit 2"
        echo "fi"
        echo "source \"$WS/activate.sh\" && exec python -m formation_bringup.cli \"\$@\""
    } > "$WS/install/formation_bringup/bin/formation.tmp"
    chmod +x "$WS/install/formation_bringup/bin/formation.tmp"
    mv -f "$WS/install/formation_bringup/bin/formation.tmp" "$WS/install/formation_bringup/bin/formation"
fi
# ---------------------------------------------------------------- 6. compiled control law
CURRENT_STEP="compiled control law"
step "6/6 loading the compiled control law (numba; compiled once on a fresh clone)"
# Without this, every process that starts before numba's cache exists compiles on its own (the 7
# agents of a first launch, a sweep's workers, the test workers: about 50 s of CPU each).
if ! (source "$WS/activate.sh" && python "$WS/warm_kernels.py"); then
    echo "[setup] WARNING: the compiled control law did not load (above); processes will compile it where first used" >&2
fi
step "done: source ros2_ws/activate.sh"
