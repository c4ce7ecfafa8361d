# hsv-tune result: adrc parameters tuned by differential evolution on the nonlinear closed loop
# (docs/tuning.md). Made by: hsv-tune --law adrc --params kp_ps2,kd_ps --bounds 1:400,1:150 --set controller.adrc.gains=constant --dispersion wide --out src/hsv_controller/hsv_controller/gains/retuned_adrc.yaml
law: adrc
spec: adrc
tuned:
  controller.adrc.kp_ps2: 1.0160189878988888
  controller.adrc.kd_ps: 130.411982290625
config:
  controller.adrc.form: standard
  controller.adrc.gains: constant
  controller.adrc.feedback: measured
  controller.adrc.kp_ps2: 1.0160189878988888
  controller.adrc.kd_ps: 130.411982290625
objective:
  definition: mean over draws of J_run = rms_err_deg + sat_weight_deg * sat_duty + fin_rate_weight_s *
    fin_tv_deg / duration_s; a failed run scores breakdown_deg * (2 - done / samples) (hsv_studies.tune_objective)
  sat_weight_deg: 1.0
  fin_rate_weight_s: 0.001
  breakdown_deg: 5.0
  start:
    objective: 0.10205842506084803
    rms_err_deg: 0.0873841571034929
    sat_duty: 0.0
    fin_rate_degps: 14.67426795735512
    failed_runs: 0
  tuned:
    objective: 0.0339627209897822
    rms_err_deg: 0.02865928371217183
    sat_duty: 4.1663889074061724e-05
    fin_rate_degps: 5.2617733885363105
    failed_runs: 0
bounds:
  controller.adrc.kp_ps2:
  - 1.0
  - 400.0
  controller.adrc.kd_ps:
  - 1.0
  - 150.0
draws:
  scenario: disturbed
  dispersion: wide
  seed: 1
  draws: 16
  rule: runs 0..draws-1 of the dispersion with this seed (as a campaign)
optimizer:
  method: scipy.optimize.differential_evolution
  rng: 1
  maxiter: 30
  popsize: 10
  tol: 0.0
  polish: false
  updating: deferred
  vectorized: true
  workers: 1
  init: latinhypercube
  candidates: 620
  runs: 9920
command: hsv-tune --law adrc --params kp_ps2,kd_ps --bounds 1:400,1:150 --set controller.adrc.gains=constant
  --dispersion wide --out src/hsv_controller/hsv_controller/gains/retuned_adrc.yaml
date: 2026-12-17 07:19 UTC
elapsed_s: 212.9
