#!/usr/bin/env bash
# Run the node graph (default: backstepping, nominal, 150 s), record a bag, print the results.
# Usage: scripts/run.sh [--controller backstepping|adrc|none] [--scenario NAME|FILE]
#        [--set key=value ...] [--duration S] [--out DIR]   (--help for all options)
# Bootstraps .venv from pinned versions on first use; DDS stays on loopback (ros_env.sh).
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_bringup.run "$@"
