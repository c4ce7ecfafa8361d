# ADRC gains (standard form, delta = (kp e + kd e_dot - f_hat)/b0) re-tuned on the winged-cone model
# at the feature points of the paper's Table 1 (section 4), as the paper did for its own vehicle.
# Made by: hsv-tune-adrc --out src/hsv_controller/hsv_controller/gains/tuned_winged_cone.yaml --seed 1 --maxiter 100 --popsize 15   (2026-12-15 10:00 UTC, 0.8 s)
# Model: nominal linearised eqs. (4)-(6) per point, a1..a7 (meta.points) from hsv_design.schedule.DesignSchedule of the default
# scenario (InitialCondition(), reentry reference T_r = 10 s, DesignConfig()), exact ZOH at 100 Hz;
# loop: hsv_eso zoh_current ESO (wo = 5 rad/s, b0 = a4, x_hat(0) = 0, fed the applied fin), measured feedback, fin +-30 deg.
# Cost: plain 1 deg pitch step, 5 s: J = ITAE [s^2, error / step] + 10 s^2 * max(0, overshoot - 5 %) + 1 s * saturated time [s].
# Optimiser: scipy differential_evolution per point, rng=1, maxiter=100, popsize=15, tol=0, polish=False, updating='deferred', vectorized=True, workers=1;
# bounds kp [1, 400] 1/s^2, kd [1, 150] 1/s (justification: hsv_design.tuning docstring).
# Per-point cost, tuned vs Table 1 (same loop and cost): 0 s 0.02375/1.779, 35 s 0.0242/0.04936, 45 s 0.02822/0.6449, 55 s 0.03357/0.5693, 75 s 0.04546/0.07286, 100 s 0.03428/0.06005, 150 s 0.02037/1.386
times_s: [0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0]  # s
kp: [84.49743399504709, 77.4572439179132, 67.03686438931376, 56.388881509542074, 43.8644370978011, 57.20739690869536, 100.21656655631244]
kd: [13.241599956659272, 12.891600777589993, 11.977864876562116, 11.040258265662331, 9.629683698658098, 10.906508035225215, 14.12676058667585]
meta:
  form: standard
  method: differential_evolution
  seed: 1
  maxiter: 100
  popsize: 15
  date: 2026-12-15 10:00 UTC
  elapsed_s: 0.8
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
    a2: 0.32641693176965914
    a4: 2.81658113319858
    a5: 0.0
    a6: 0.037083460081406686
    a3: 0.0
    a7: 0.0
    cost: 0.02375326119966978
    table1_cost: 1.7794612248819905
    spectral_radius: 0.9996292666685034
    nfev: 3030
  - t_s: 35.0
    a1: -0.06248447938654368
    a2: 0.06568659476873584
    a4: 2.581908130600262
    a5: 3.174508845965844e-05
    a6: 0.0345271004371602
    a3: 0.0
    a7: 0.0
    cost: 0.02420417762582012
    table1_cost: 0.04935667098204523
    spectral_radius: 0.9996551121131041
    nfev: 3030
  - t_s: 45.0
    a1: -0.0528630568498429
    a2: 0.09813396615550937
    a4: 2.23456214631838
    a5: 4.872782456369479e-05
    a6: 0.030043317965001114
    a3: 0.0
    a7: 0.0
    cost: 0.028223323460988957
    table1_cost: 0.6448683700869959
    spectral_radius: 0.9997001071280899
    nfev: 3030
  - t_s: 55.0
    a1: -0.044358418023923166
    a2: 0.09160876311504945
    a4: 1.8796293836661397
    a5: 5.335456688442561e-05
    a6: 0.02538554395248611
    a3: 0.0
    a7: 0.0
    cost: 0.033568435214401914
    table1_cost: 0.5692656408388153
    spectral_radius: 0.9997467165509594
    nfev: 3030
  - t_s: 75.0
    a1: -0.03093989756198808
    a2: 0.30118890713347696
    a4: 1.4621479032605855
    a5: 5.899533113281394e-06
    a6: 0.01985099827849359
    a3: 0.0
    a7: 0.0
    cost: 0.045464019238531425
    table1_cost: 0.07286153097507762
    spectral_radius: 0.9998015851271987
    nfev: 3030
  - t_s: 100.0
    a1: -0.04169586109619037
    a2: 0.23908131193248128
    a4: 1.90691323029211
    a5: -6.841543372557647e-05
    a6: 0.02598024814808183
    a3: 0.0
    a7: 0.0
    cost: 0.03428158334125596
    table1_cost: 0.06004875281510967
    spectral_radius: 0.9997395645132812
    nfev: 3030
  - t_s: 150.0
    a1: -0.07569103307398167
    a2: 0.36551075413349027
    a4: 3.3405522185822023
    a5: -6.1051536399183e-06
    a6: 0.046531403922312344
    a3: 0.0
    a7: 0.0
    cost: 0.020365086282469653
    table1_cost: 1.3860328882599404
    spectral_radius: 0.9995347817370385
    nfev: 3030
