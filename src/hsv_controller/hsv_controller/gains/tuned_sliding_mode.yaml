# hsv-tune result: sliding_mode parameters tuned by differential evolution on the nonlinear closed loop
# (docs/tuning.md). Made by: hsv-tune --law sliding_mode --params lambda_ps,k_radps2,phi_radps --bounds 0.5:20,0.01:10,0.001:1 --dispersion wide --maxiter 40 --out src/hsv_controller/hsv_controller/gains/tuned_sliding_mode.yaml
law: sliding_mode
spec: sliding_mode
tuned:
  controller.sliding_mode.lambda_ps: 3.6935000233272426
  controller.sliding_mode.k_radps2: 3.3199912447017175
  controller.sliding_mode.phi_radps: 0.22278660103321407
config:
  controller.sliding_mode.lambda_ps: 3.6935000233272426
  controller.sliding_mode.k_radps2: 3.3199912447017175
  controller.sliding_mode.phi_radps: 0.22278660103321407
  controller.sliding_mode.feedback: measured
objective:
  definition: mean over draws of J_run = rms_err_deg + sat_weight_deg * sat_duty + fin_rate_weight_s *
    fin_tv_deg / duration_s; a failed run scores breakdown_deg * (2 - done / samples) (hsv_studies.tune_objective)
  sat_weight_deg: 1.0
  fin_rate_weight_s: 0.001
  breakdown_deg: 5.0
  start:
    objective: 1.4690873586400999
    rms_err_deg: 0.0034896890631728825
    sat_duty: 0.0016832211185920938
    fin_rate_degps: 1463.9144484583348
    failed_runs: 0
  tuned:
    objective: 0.0665929353197239
    rms_err_deg: 0.03414034717743229
    sat_duty: 0.0
    fin_rate_degps: 32.45258814229162
    failed_runs: 0
bounds:
  controller.sliding_mode.lambda_ps:
  - 0.5
  - 20.0
  controller.sliding_mode.k_radps2:
  - 0.01
  - 10.0
  controller.sliding_mode.phi_radps:
  - 0.001
  - 1.0
draws:
  scenario: disturbed
  dispersion: wide
  seed: 1
  draws: 16
  rule: runs 0..draws-1 of the dispersion with this seed (as a campaign)
optimizer:
  method: scipy.optimize.differential_evolution
  rng: 1
  maxiter: 40
  popsize: 10
  tol: 0.0
  polish: false
  updating: deferred
  vectorized: true
  workers: 1
  init: latinhypercube
  candidates: 1230
  runs: 19680
command: hsv-tune --law sliding_mode --params lambda_ps,k_radps2,phi_radps --bounds 0.5:20,0.01:10,0.001:1
  --dispersion wide --maxiter 40 --out src/hsv_controller/hsv_controller/gains/tuned_sliding_mode.yaml
date: 2026-12-17 07:15 UTC
elapsed_s: 534.4
