# The uncertainty the paper claims robustness against: mass and inertia within ±20 % of the
# nominal vehicle (uniform), and the disturbance moment's phase unknown (uniform over a period).
# Run on top of a scenario (e.g. --scenario disturbed: M_gz = 1.5e6 sin(0.5 t + phase) N m);
# the values drawn replace the scenario's.
name: paper
description: mass and inertia x U[0.8, 1.2), disturbance phase U[0, 2 pi)
parameters:
  plant.mass_scale: {uniform: {lo: 0.8, hi: 1.2}}            # plant m / nominal m
  plant.inertia_scale: {uniform: {lo: 0.8, hi: 1.2}}         # plant J_z / nominal J_z
  plant.disturbance_phase_rad: {uniform: {lo: 0.0, hi: 6.283185307179586}}   # rad
