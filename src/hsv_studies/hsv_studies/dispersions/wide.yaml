# A wider study: the paper's mass/inertia/phase set, plus the disturbance amplitude, the entry
# condition (altitude, speed; the controller's design stays at the scenario's nominal start),
# the observer bandwidth and measurement noise with its own seed per run. Bounds keep the
# nominal trajectory inside the winged-cone fit box (docs/model.md, "Fit-validity box").
name: wide
description: paper set + amplitude U[0.5e6, 2.5e6) N m, h ~ N(33528, 300^2) m, V ~ N(4590, 50^2) m/s, omega_o U[3, 8) rad/s, pitch noise 0.01 deg with a seed per run
parameters:
  plant.mass_scale: {uniform: {lo: 0.8, hi: 1.2}}            # plant m / nominal m
  plant.inertia_scale: {uniform: {lo: 0.8, hi: 1.2}}         # plant J_z / nominal J_z
  plant.disturbance_phase_rad: {uniform: {lo: 0.0, hi: 6.283185307179586}}   # rad
  plant.disturbance_amplitude_nm: {uniform: {lo: 5.0e5, hi: 2.5e6}}         # N m
  initial.altitude_m: {normal: {mean: 33528.0, std: 300.0, lo: 32628.0, hi: 34428.0}}  # m, ±3 sigma
  initial.speed_mps: {normal: {mean: 4590.0, std: 50.0, lo: 4440.0, hi: 4740.0}}       # m/s, ±3 sigma
  eso.bandwidth_radps: {uniform: {lo: 3.0, hi: 8.0}}         # rad/s
  plant.pitch_noise_std_deg: {fixed: 0.01}                   # deg, 1 sigma
  plant.noise_seed: {integer: {lo: 0, hi: 2147483647}}       # PCG64 seed of the noise
