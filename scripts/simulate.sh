#!/usr/bin/env bash
# Run the closed loop offline, compiled, in one process (the nodes' kernels), write a bag, print the results.
# Usage: scripts/simulate.sh [--controller backstepping|adrc] [--scenario NAME|FILE]
#        [--set key=value ...] [--duration S] [--out DIR]   (--help for all options)
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_bringup.offline "$@"
