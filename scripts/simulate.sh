#!/usr/bin/env bash
# Run the closed loop offline in one process (same cores as the nodes), write a bag, print the results.
# Usage: scripts/simulate.sh [--controller backstepping|adrc] [--scenario NAME|FILE]
#        [--set key=value ...] [--duration S] [--out DIR]   (--help for all options)
# Bootstraps .venv from pinned versions on first use; DDS stays on loopback (ros_env.sh).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/scripts/bootstrap.sh"
# shellcheck source=scripts/ros_env.sh
source "$repo/scripts/ros_env.sh"
exec "$repo/.venv/bin/python" -m hsv_bringup.offline "$@"
