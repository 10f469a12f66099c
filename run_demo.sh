#!/usr/bin/env bash
# Run the demo: create .venv if missing, install requirements.txt (skipped when unchanged)
# and the package (always, non-editable), then start the planner node on the built-in demo
# world with a demo client (python -m cellmap_planner.ros.demo), on loopback DDS in a ROS domain
# of its own.  Extra arguments go to the demo:  ./run_demo.sh --help
# Environment: PYTHON, CELLMAP_ROS_DOMAIN_ID as for run_tests.sh; CELLMAP_DEMO_TIMEOUT
# (seconds, default 600) bounds the demo, whose processes are all stopped when it ends.
set -euo pipefail

# The venv, install and ROS environment functions are shared with run_tests.sh (sourcing it
# defines them; it runs the suite only when executed).
# shellcheck source=run_tests.sh
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/run_tests.sh"

demo_timeout="${CELLMAP_DEMO_TIMEOUT:-600}"
if ! [[ "$demo_timeout" =~ ^[1-9][0-9]*$ ]]; then
    cellmap_log "error: CELLMAP_DEMO_TIMEOUT=$demo_timeout is not a number of seconds"
    exit 1
fi
cellmap_setup_venv
cellmap_ros_env
cellmap_shm_snapshot
cellmap_log "ROS_DOMAIN_ID=$ROS_DOMAIN_ID, ROS logs in $ROS_LOG_DIR"
cd "$CELLMAP_ROOT"
rc=0
cellmap_run_bounded "$demo_timeout" "$CELLMAP_VENV/bin/python" -m cellmap_planner.ros.demo "$@" \
    || rc=$?
cellmap_shm_cleanup
case "$rc" in
    0) rm -rf "$CELLMAP_ROS_LOG_DIR" ;;
    124) cellmap_log "error: the demo did not finish within ${demo_timeout} s" \
        "(CELLMAP_DEMO_TIMEOUT); ROS logs kept in $ROS_LOG_DIR" ;;
    *) cellmap_log "the demo failed (exit $rc); ROS logs kept in $ROS_LOG_DIR" ;;
esac
exit "$rc"
