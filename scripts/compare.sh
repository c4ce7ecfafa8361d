#!/usr/bin/env bash
# Compare run bags: metrics table (Markdown + JSON) and overlay figures (PNG) in one directory.
# Usage: scripts/compare.sh BAG [BAG ...] [--out DIR]   (BAG: bag directory or run directory with bag/)
# Bootstraps .venv from pinned versions on first use; DDS stays on loopback (ros_env.sh).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/scripts/bootstrap.sh"
# shellcheck source=scripts/ros_env.sh
source "$repo/scripts/ros_env.sh"
exec "$repo/.venv/bin/python" -m hsv_bringup.compare "$@"
