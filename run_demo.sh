#!/usr/bin/env bash
# Run the demo: create .venv if missing, install requirements.txt (skipped when unchanged)
# and the package (always, non-editable), then start the planner node on the built-in demo
# world with a demo client (python -m cellmap_planner.ros.demo), on loopback DDS in a ROS domain
# of its own.  Extra arguments go to the demo:  ./run_demo.sh --help
# Environment: PYTHON, CELLMAP_ROS_DOMAIN_ID as for run_tests.sh; CELLMAP_DEMO_TIMEOUT
# (seconds, default 600) bounds the demo, whose processes are all stopped when it ends.
set -euo pipefail

# The venv bootstrap is shared with run_tests.sh (sourcing it defines the functions; it runs
# the suite only when executed); the run itself is tools/run.py.
# shellcheck source=run_tests.sh
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/run_tests.sh"

cellmap_setup_venv
cellmap_run demo -- "$@"
