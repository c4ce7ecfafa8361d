#!/usr/bin/env bash
# Inspect a run bag: ros2-bag-info summary plus the run's scenario; echo a topic; export a topic as CSV.
# Usage: scripts/inspect.sh BAG [--echo TOPIC [--limit N] | --csv TOPIC [--out FILE]]
# Bootstraps .venv from pinned versions on first use; DDS stays on loopback (ros_env.sh).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/scripts/bootstrap.sh"
# shellcheck source=scripts/ros_env.sh
source "$repo/scripts/ros_env.sh"
exec "$repo/.venv/bin/python" -m hsv_bringup.inspect "$@"
