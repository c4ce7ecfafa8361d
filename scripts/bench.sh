#!/usr/bin/env bash
# Speed benchmark (prints numbers, asserts nothing): offline runner, node graph, middleware
# floor. Usage: scripts/bench.sh [--duration S]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/scripts/bootstrap.sh"
# shellcheck source=scripts/ros_env.sh
source "$repo/scripts/ros_env.sh"
exec "$repo/.venv/bin/python" "$repo/scripts/bench.py" "$@"
