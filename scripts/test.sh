#!/usr/bin/env bash
# Run the whole test suite. Builds/refreshes .venv from pinned versions first (bootstrap.sh).
# Extra arguments go to pytest, e.g. scripts/test.sh -k eso -x
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/scripts/bootstrap.sh"
# shellcheck source=scripts/ros_env.sh
source "$repo/scripts/ros_env.sh"      # loopback-only DDS; tests pick their own ROS_DOMAIN_ID
cd "$repo"
exec "$repo/.venv/bin/python" -m pytest "$@"
