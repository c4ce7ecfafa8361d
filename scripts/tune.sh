#!/usr/bin/env bash
# Tune any law's parameters by differential evolution on the nonlinear closed loop (many dispersed draws per candidate).
# Usage: scripts/tune.sh --law sliding_mode --params lambda_ps,k_radps2,phi_radps --bounds 0.5:50,0.01:20,0.001:1 --out tuned.yaml [--draws 16 --seed 1 --maxiter 30 --popsize 10]
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
exec "$HSV_VENV_PYTHON" -m hsv_studies.tune "$@"
