#!/usr/bin/env bash
# Compare run bags: metrics table (Markdown + JSON), each law's internals with their units, and overlay figures (PNG) in one directory.
# Usage: scripts/compare.sh BAG [BAG ...] [--out DIR]   (BAG: bag directory or run directory with bag/)
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_studies.compare "$@"
