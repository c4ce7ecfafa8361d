#!/usr/bin/env bash
# Dispersion campaign: many paired Monte Carlo runs of both laws, statistics, figures, worst-case search.
# Usage: scripts/campaign.sh --scenario disturbed --controller backstepping,adrc --runs 1000 --dispersion paper --seed 1 --out campaigns/x
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_studies.campaign "$@"
