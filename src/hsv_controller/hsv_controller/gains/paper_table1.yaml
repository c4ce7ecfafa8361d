# ADRC gains of the paper, Table 1 "Control gains at feature points" (section 4, used with the
# ADRC law eq. (36)), copied verbatim. The paper tuned them by a genetic algorithm on its own
# (unpublished) vehicle's nominal linearised model and interpolated them in time; they are not
# guaranteed for our winged-cone model (see tuned_winged_cone.yaml and hsv_design.tuning).
# Interpolation: linear in time between feature points, constant outside (GainTable.at).
times_s: [0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0]  # s
kp: [71.35, 96.30, 60.58, 73.46, 62.73, 67.80, 15.04]
kd: [103.16, 19.25, 9.03, 10.21, 11.69, 15.91, 19.12]
meta:
  source: 'paper, Table 1 (feature-point gains of the ADRC baseline, eq. 36)'
