#!/usr/bin/env bash
# Replay a run bag on its topics with /clock from the bag, as ros2 bag play --clock does.
# Usage: scripts/replay.sh BAG [--rate R] [--loop [N]] [--topics T ...|--exclude T ...] (--help for all)
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_bringup.replay "$@"
