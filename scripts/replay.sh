#!/usr/bin/env bash
# Replay a run bag on its topics with /clock from the bag (rate, loop, topic selection, remaps, ...).
# Usage: scripts/replay.sh BAG [--rate R] [--loop] [--topics T ...|--exclude T ...] [--start-offset S]
#        [--remap OLD:=NEW] [--wait-for-subscribers N] [--wait-for TOPIC:=N] [--domain-id D]  (--help for all)
# Bootstraps .venv from pinned versions on first use; DDS stays on loopback (ros_env.sh).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/scripts/bootstrap.sh"
# shellcheck source=scripts/ros_env.sh
source "$repo/scripts/ros_env.sh"
exec "$repo/.venv/bin/python" -m hsv_bringup.replay "$@"
