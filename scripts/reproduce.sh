#!/usr/bin/env bash
# Reproduce the paper's comparison: every law (default the shipped three: backstepping, adrc,
# sliding_mode) through the node graph on the paper's two sets (+ the paper-literal disturbance),
# corners, variants and a paired campaign, then docs/results.md, docs/figures/ and the README's
# result blocks. Usage: scripts/reproduce.sh [--controller LAWS] [--out-dir docs] [--duration S]
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$HSV_REPO"
exec "$HSV_VENV_PYTHON" -m hsv_studies.reproduce --readme README.md "$@"
