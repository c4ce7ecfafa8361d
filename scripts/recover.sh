#!/usr/bin/env bash
# Rebuild a readable bag from whatever complete data a broken one holds (ros2 bag reindex / mcap recover).
# Usage: scripts/recover.sh BAG [--out NEW]
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_bag.recover "$@"
