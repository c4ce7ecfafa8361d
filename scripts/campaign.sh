#!/usr/bin/env bash
# Dispersion campaign: many paired Monte Carlo runs of any laws, statistics, figures, worst-case search.
# Usage: scripts/campaign.sh --scenario disturbed --controller backstepping,adrc,sliding_mode --runs 1000 --dispersion paper --seed 1 --out campaigns/x
#   --controller takes any law spec: a shipped name, an installed package's (pd_example) or module.path:NAME
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_studies.campaign "$@"
