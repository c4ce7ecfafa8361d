#!/usr/bin/env bash
# Speed benchmark (prints numbers, asserts nothing): compiled loop, offline runner, batch engine,
# campaign, node graph and the middleware bounds. Usage: scripts/bench.sh [--quick]
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" "$HSV_REPO/scripts/bench.py" "$@"
