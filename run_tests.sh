#!/usr/bin/env bash
# Run the whole test suite: create .venv if missing, install requirements.txt (skipped when
# unchanged) and the package itself (always, non-editable, like a real install), then run
# pytest on loopback DDS under an outer timeout.  Extra arguments go to pytest:
#     ./run_tests.sh -k database -x
# Environment: PYTHON (interpreter for a new .venv, default python3), CELLMAP_ROS_DOMAIN_ID
# (force a ROS domain id instead of a free random one in 1..100), CELLMAP_TEST_TIMEOUT
# (seconds for the whole run, default 1200; 0: no outer timeout, pytest in the foreground,
# for --pdb).
#
# This file only bootstraps the venv; the run itself (ROS environment, domain lock, timeout,
# process group, /dev/shm cleanup) is tools/run.py.  run_demo.sh sources this
# file for cellmap_setup_venv; the suite runs only when this file is executed.
set -euo pipefail

CELLMAP_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
CELLMAP_VENV="$CELLMAP_ROOT/.venv"

cellmap_log() {
    printf '[%s] %s\n' "$(basename "$0")" "$*" >&2
}

# pip in the venv, quiet (errors still show).  This kind of machine lists local package
# indexes in its pip configuration that do not exist for most packages; pip warns about
# each of them, so those lines are dropped.
cellmap_pip() {
    "$CELLMAP_VENV/bin/python" -m pip --disable-pip-version-check --no-input -q "$@" \
        2> >(grep -v 'is ignored: it is neither a file nor a directory' >&2)
}

cellmap_setup_venv() {
    local python="${PYTHON:-python3}" lock_fd stamp want have stage
    if ! command -v "$python" > /dev/null; then
        cellmap_log "error: $python not found; Python 3.10+ with the venv module is needed"
        return 1
    fi
    if ! "$python" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then
        cellmap_log "error: $("$python" --version 2>&1) is too old; Python 3.10+ is needed"
        return 1
    fi
    # One installer at a time per checkout (a demo and a test run may start together).
    exec {lock_fd}> "/tmp/cellmap_planner-venv-$(printf '%s' "$CELLMAP_VENV" \
        | sha256sum | cut -c1-16).lock"
    flock "$lock_fd"

    if ! "$CELLMAP_VENV/bin/python" -c '' 2> /dev/null; then
        cellmap_log "creating $CELLMAP_VENV with $("$python" --version 2>&1)"
        "$python" -m venv --clear "$CELLMAP_VENV"
    fi
    # Keep ament_flake8's directory walk and colcon's package crawl out of the venv.
    touch "$CELLMAP_VENV/AMENT_IGNORE" "$CELLMAP_VENV/COLCON_IGNORE"

    stamp="$CELLMAP_VENV/.cellmap-requirements.sha256"
    want="$( (cat "$CELLMAP_ROOT/requirements.txt"; "$CELLMAP_VENV/bin/python" --version) \
        | sha256sum | cut -d' ' -f1)"
    have="$(cat "$stamp" 2> /dev/null || true)"
    if [[ "$want" != "$have" ]]; then
        cellmap_log 'installing requirements.txt into .venv (about a minute on a fresh venv)'
        rm -f "$stamp"
        if ! cellmap_pip install -r "$CELLMAP_ROOT/requirements.txt"; then
            cellmap_log 'error: installing requirements.txt failed (it needs PyPI)'
            return 1
        fi
        printf '%s\n' "$want" > "$stamp"
    fi

    # Install from a clean copy of the sources: building in the checkout would leave build/
    # and *.egg-info behind, and setuptools would package stale modules from build/lib.
    stage="$(mktemp -d -t cellmap_planner-src.XXXXXX)"
    tar -C "$CELLMAP_ROOT" \
        --exclude=./.git --exclude=./.venv --exclude=./build --exclude=./install \
        --exclude=./log --exclude=./out --exclude=./.pytest_cache --exclude=./.hypothesis \
        --exclude='*.egg-info' --exclude=__pycache__ -cf - . | tar -C "$stage" -xf -
    if ! cellmap_pip install --no-deps --no-build-isolation --force-reinstall "$stage"; then
        rm -rf "$stage"
        cellmap_log 'error: installing cellmap_planner into .venv failed'
        return 1
    fi
    rm -rf "$stage"

    exec {lock_fd}>&-
}

# Hand over to the runner (tools/run.py, not installed), as the venv's Python with the package
# just installed (-I: the installed package, not the sources in the checkout's folders, and no
# PYTHON* variables).
cellmap_run() {
    cd "$CELLMAP_ROOT"
    exec "$CELLMAP_VENV/bin/python" -I "$CELLMAP_ROOT/tools/run.py" "$@"
}

if [[ "${BASH_SOURCE[0]}" == "$0" ]]; then
    cellmap_setup_venv
    cellmap_run tests -- "$@"
fi
