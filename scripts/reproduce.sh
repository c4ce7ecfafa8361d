#!/usr/bin/env bash
# Reproduce the paper's comparison: both controllers through the node graph on the paper's two
# sets (+ the paper-literal disturbance), dispersion and variants offline, then docs/results.md
# and docs/figures/. Usage: scripts/reproduce.sh [--out-dir docs] [--duration S]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/scripts/bootstrap.sh"
# shellcheck source=scripts/ros_env.sh
source "$repo/scripts/ros_env.sh"
cd "$repo"
exec "$repo/.venv/bin/python" -m hsv_bringup.reproduce "$@"
