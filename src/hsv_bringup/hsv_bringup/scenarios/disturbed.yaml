# Paper's second comparison set: sinusoidal disturbance moment, +20 % mass, -20 % inertia,
# abrupt reference changes. The moment is scaled to this vehicle: the paper's 2e3 N m is
# 0.014 % of the winged-cone's fin authority; 1.5e6 N m is about 11 % (0.16 rad/s^2).
# Run the paper-literal amplitude with --set plant.disturbance_amplitude_nm=2000.
name: disturbed
description: M_gz = 1.5e6 sin(0.5 t) N m (scaled), mass x1.2, inertia x0.8, abrupt reference (T_r = 1 s)
duration_s: 150.0            # s
sample_rate_hz: 100.0        # Hz
initial:
  altitude_m: 33528.0        # m
  speed_mps: 4590.0          # m/s
  flight_path_deg: 0.0       # deg
  trim: true                 # trimmed for the plant's own (uncertain) mass and inertia
plant:
  mass_scale: 1.2            # plant m / nominal (controller and observer keep nominal values)
  inertia_scale: 0.8         # plant J_z / nominal
  earth: flat
  fin_limit_deg: 30.0        # deg
  substeps: 1
  disturbance_amplitude_nm: 1.5e6    # N m (scaled; paper-literal 2e3)
  disturbance_frequency_radps: 0.5   # rad/s, the paper's sin(0.5 t)
  disturbance_phase_rad: 0.0         # rad
design:
  b0_source: schedule
  feature_times_s: [0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0]   # s
reference:
  profile: reentry
  transition_s: 1.0          # s, T_r: abrupt reference changes
eso:
  bandwidth_radps: 5.0       # rad/s
  form: zoh_current
  initial_estimate: zero
controller:
  backstepping:
    law: printed
  adrc:
    form: standard
    gains: paper
