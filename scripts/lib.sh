# shellcheck shell=bash
# Sourced by every command script: builds/refreshes .venv from the pinned lock (bootstrap.sh),
# then sets the loopback-only ROS environment (ros_env.sh). Afterwards "$HSV_VENV_PYTHON" is the
# project's interpreter and "$HSV_REPO" the repository root.
set -euo pipefail
HSV_REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$HSV_REPO/scripts/bootstrap.sh"
# shellcheck source=scripts/ros_env.sh
source "$HSV_REPO/scripts/ros_env.sh"
HSV_VENV_PYTHON="$HSV_REPO/.venv/bin/python"
