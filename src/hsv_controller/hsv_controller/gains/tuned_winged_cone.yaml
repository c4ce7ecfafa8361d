# ADRC gains (standard form, delta = (kp e + kd e_dot - f_hat)/b0) re-tuned on the winged-cone model
# at the feature points of the paper's Table 1 (section 4), as the paper did for its own vehicle.
# Made by: hsv-tune-adrc --out src/hsv_controller/hsv_controller/gains/tuned_winged_cone.yaml --seed 1 --maxiter 100 --popsize 15   (2026-12-13 18:34 UTC, 63.1 s)
# Model: nominal linearised eqs. (4)-(6) per point, a1..a7 (meta.points) from hsv_plant.schedule.DesignSchedule of the default
# scenario (InitialCondition(), reentry reference T_r = 10 s, DesignConfig()), exact ZOH at 100 Hz;
# loop: hsv_eso zoh_current ESO (wo = 5 rad/s, b0 = a4, x_hat(0) = 0, fed the applied fin), measured feedback, fin +-30 deg.
# Cost: plain 1 deg pitch step, 5 s: J = ITAE [s^2, error / step] + 10 s^2 * max(0, overshoot - 5 %) + 1 s * saturated time [s].
# Optimiser: scipy differential_evolution per point, rng=1, maxiter=100, popsize=15, tol=0, polish=False, updating='deferred', workers=1;
# bounds kp [1, 400] 1/s^2, kd [1, 150] 1/s (justification: hsv_controller.tuning docstring).
# Per-point cost, tuned vs Table 1 (same loop and cost): 0 s 0.02375/1.779, 35 s 0.0242/0.04936, 45 s 0.02822/0.6449, 55 s 0.03357/0.5693, 75 s 0.04546/0.07286, 100 s 0.03428/0.06005, 150 s 0.02037/1.386
times_s: [0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0]  # s
kp: [84.49743399504709, 77.45724391841598, 67.0368643894389, 56.388881508762836, 43.86443710956078, 57.20739693925796, 100.21656631484939]
kd: [13.241599956659272, 12.891600777723376, 11.97786488272154, 11.040258265633753, 9.629683694238366, 10.906508037880727, 14.12676055480803]
meta:
  form: standard
  method: differential_evolution
  seed: 1
  maxiter: 100
  popsize: 15
  date: 2026-12-13 18:34 UTC
  elapsed_s: 63.1
  tuning_config:
    sample_rate_hz: 100.0
    horizon_s: 5.0
    step_deg: 1.0
    fin_limit_deg: 30.0
    eso_bandwidth_radps: 5.0
    eso_form: zoh_current
    overshoot_allow_pct: 5.0
    overshoot_weight_s2: 10.0
    saturation_weight_s: 1.0
    kp_min: 1.0
    kp_max: 400.0
    kd_min: 1.0
    kd_max: 150.0
  points:
  - t_s: 0.0
    a1: -0.05997641447900182
    a2: 0.3264169317696584
    a4: 2.81658113319858
    a5: 0.0
    a6: 0.037083460081406686
    a3: 0.0
    a7: 0.0
    cost: 0.023753261199669785
    table1_cost: 1.7794612248819905
    spectral_radius: 0.9996292666685035
    nfev: 3030
  - t_s: 35.0
    a1: -0.062484479386695845
    a2: 0.06568659477691165
    a4: 2.58190813061777
    a5: 3.174508846238108e-05
    a6: 0.03452710043740799
    a3: 0.0
    a7: 0.0
    cost: 0.024204177625712846
    table1_cost: 0.049356670982030934
    spectral_radius: 0.9996551121131021
    nfev: 3030
  - t_s: 45.0
    a1: -0.05286305684962901
    a2: 0.09813396616062096
    a4: 2.2345621463161156
    a5: 4.87278245658345e-05
    a6: 0.030043317964981647
    a3: 0.0
    a7: 0.0
    cost: 0.028223323461047417
    table1_cost: 0.644868370087806
    spectral_radius: 0.9997001071280901
    nfev: 3030
  - t_s: 55.0
    a1: -0.04435841802355207
    a2: 0.09160876311741292
    a4: 1.8796293836540003
    a5: 5.3354566885880195e-05
    a6: 0.0253855439523305
    a3: 0.0
    a7: 0.0
    cost: 0.033568435214922865
    table1_cost: 0.5692656408391024
    spectral_radius: 0.9997467165509609
    nfev: 3030
  - t_s: 75.0
    a1: -0.030939897570037834
    a2: 0.30118890713103064
    a4: 1.4621479036534153
    a5: 5.899533060850848e-06
    a6: 0.019850998283719543
    a3: 0.0
    a7: 0.0
    cost: 0.04546401922624086
    table1_cost: 0.07286153097338319
    spectral_radius: 0.9998015851271458
    nfev: 3030
  - t_s: 100.0
    a1: -0.041695861118799325
    a2: 0.2390813120347753
    a4: 1.9069132313133141
    a5: -6.841543373776878e-05
    a6: 0.02598024816189981
    a3: 0.0
    a7: 0.0
    cost: 0.03428158332422662
    table1_cost: 0.06004875281348436
    spectral_radius: 0.9997395645131433
    nfev: 3030
  - t_s: 150.0
    a1: -0.07569103289970887
    a2: 0.3655107528292146
    a4: 3.3405522104970733
    a5: -6.105153758376975e-06
    a6: 0.046531403809809704
    a3: 0.0
    a7: 0.0
    cost: 0.02036508632369591
    table1_cost: 1.3860328883477697
    spectral_radius: 0.9995347817381616
    nfev: 3030
