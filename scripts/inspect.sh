#!/usr/bin/env bash
# Inspect a run bag: ros2-bag-info summary, integrity check, the run's scenario; echo a topic; export CSV.
# Usage: scripts/inspect.sh BAG [--echo TOPIC [--limit N] | --csv TOPIC [--out FILE]]
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_bag.inspect "$@"
