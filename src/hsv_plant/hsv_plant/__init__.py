"""Winged-cone hypersonic vehicle pitch-plane plant: model, trim, linearisation, design schedule,
simulator (ROS-free math; the ROS plant node only wraps :class:`simulator.PlantSimulator`).

Where each equation of the paper lives:

* ``vehicle.py``    constants and the aerodynamic fits C_L, C_D, C_M of eq. (2) (winged-cone
  curve fits, docs/model.md), their analytic partials, the fit-validity box.
* ``atmosphere.py`` ρ(h) and a(h), US Standard Atmosphere 1976 (q̄ = ½ ρ V² of eq. 2).
* ``dynamics.py``   the equations of motion eq. (1) (flat Earth; spherical option), the fin
  limit σ(δ)δ of eq. (9), the disturbance moment M_gz, actuator lag; :class:`PlantConfig`.
* ``simulator.py``  fixed-step RK4 with zero-order-hold fin, measurement noise, and the true
  lumped disturbance f of eqs. (7)-(8); :class:`InitialCondition`.
* ``trim.py``       θ̇ = 0, ω̇ = 0 of eq. (1) solved for (α, δ).
* ``linearize.py``  a1..a7 of the small-perturbation model, eqs. (3)-(6).
* ``schedule.py``   a1..a7 and b0 = a4 (the ESO gain of eq. 15) at the feature times of the
  paper's Table 1 along the nominal trajectory; :class:`DesignConfig`.
* ``cli.py``        ``hsv-trim``.

Modules are imported on demand (``from hsv_plant.simulator import PlantSimulator``); importing
the package itself loads nothing heavy.
"""
