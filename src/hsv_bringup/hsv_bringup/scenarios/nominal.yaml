# Paper's first comparison set: nominal vehicle, no disturbance, smooth reentry reference.
# Units are in the key names (SI, degrees only where a person reads them). Any key not given
# takes the default documented in its dataclass (see README, "Scenarios").
name: nominal
description: nominal mass and inertia, no disturbance moment, smooth reference (T_r = 10 s)
duration_s: 150.0            # s, the paper's run length
sample_rate_hz: 100.0        # Hz, the paper's 100 samples per second
initial:
  altitude_m: 33528.0        # m (110 kft, the winged-cone design point)
  speed_mps: 4590.0          # m/s (Mach 15.0)
  flight_path_deg: 0.0       # deg, level start
  trim: true                 # start trimmed: alpha, fin from trim(), pitch rate 0
plant:
  mass_scale: 1.0            # plant m / nominal
  inertia_scale: 1.0         # plant J_z / nominal
  earth: flat                # the paper's eq. (1)
  fin_limit_deg: 30.0        # deg, the paper's saturation (eq. 9)
  substeps: 1                # RK4 steps per 10 ms sample
  disturbance_amplitude_nm: 0.0   # N m, no M_gz
design:
  b0_source: schedule        # b0 = a4 at the paper's feature times, interpolated in time
  feature_times_s: [0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0]   # s (Table 1)
reference:
  profile: reentry
  transition_s: 10.0         # s, T_r: smooth changes
eso:
  bandwidth_radps: 5.0       # rad/s, the paper's omega_o
  form: zoh_current
  initial_estimate: zero     # the paper's x_hat(0) = 0
controller:
  backstepping:              # the paper's gains (Section 4)
    c1: 10.0                 # 1/s
    c2: 20.0                 # 1/s
    c: 3.0                   # s/rad
    lambda1: 0.1
    lambda2: 0.1
    gamma_hat0: 0.1
    eta_hat0: 0.1            # rad/s^2
    law: printed             # eq. (25) as printed
  adrc:
    form: standard           # (kp e + kd e_dot - f_hat) / b0
    gains: paper             # Table 1
