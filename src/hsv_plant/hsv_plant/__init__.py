"""Winged-cone hypersonic vehicle pitch-plane plant: model, simulator, plant node (ROS-free
math; the ROS plant node only wraps :class:`simulator.PlantSimulator`).

Where each equation of the paper lives:

* ``vehicle.py``    constants and the aerodynamic fits C_L, C_D, C_M of eq. (2) (winged-cone
  curve fits, docs/model.md), their analytic partials, the fit-validity box.
* ``atmosphere.py`` ρ(h) and a(h), US Standard Atmosphere 1976 (q̄ = ½ ρ V² of eq. 2).
* ``dynamics.py``   the equations of motion eq. (1) (flat Earth; spherical option), the fin
  limit σ(δ)δ of eq. (9), the disturbance moment M_gz, actuator lag; :class:`PlantConfig`.
* ``simulator.py``  fixed-step RK4 with zero-order-hold fin and measurement noise, from the
  initial state the run gives it; :class:`InitialState`.

Trim, linearisation (eqs. 3-6) and the design schedule are design work on this model
(``hsv_design``): the plant takes its initial state as data (the run's trim, computed once).
Modules are imported on demand (``from hsv_plant.simulator import PlantSimulator``); importing
the package itself loads nothing heavy.
"""
