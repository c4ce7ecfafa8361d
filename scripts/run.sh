#!/usr/bin/env bash
# Run the node graph (default: backstepping, nominal, 150 s), record a bag, print the results.
# Usage: scripts/run.sh [--controller backstepping|adrc|none] [--scenario NAME|FILE]
#        [--set key=value ...] [--duration S] [--out DIR]   (--help for all options)
# Bootstraps .venv from pinned versions on first use; DDS stays on loopback (ros_env.sh).
# Ctrl-C at any instant: one line and exit code 130. Until hsv-run runs, this script's traps
# say it (bash runs a trap once the step it waits for has ended); the exec keeps SIGINT and
# SIGTERM blocked until hsv-run's first line takes them over, so one that arrives while the
# interpreter starts is handled by hsv-run, never a traceback.
trap 'echo "run.sh: interrupted (SIGINT) before hsv-run started" >&2; exit 130' INT
trap 'echo "run.sh: interrupted (SIGTERM) before hsv-run started" >&2; exit 130' TERM
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
if env --block-signal=INT true 2>/dev/null; then     # coreutils >= 8.31
  exec env --block-signal=INT --block-signal=TERM "$HSV_VENV_PYTHON" -m hsv_bringup.run "$@"
fi
exec "$HSV_VENV_PYTHON" -m hsv_bringup.run "$@"
