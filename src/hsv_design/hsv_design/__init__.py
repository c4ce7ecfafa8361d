"""Design-time work on the vehicle, the reference and the laws together (ROS-free).

The math packages stand side by side (hsv_plant, hsv_reference, hsv_eso and hsv_controller
import none of each other, only the contract package hsv_msgs_py); the design composes them,
and the run (hsv_bringup) and the studies (hsv_studies) compose the design:

* ``kernels.py``        the trim Newton kernel and the nominal trajectory (RK4 of eq. 1 with
  the pitch on the reference), compiled;
* ``trim.py``           θ̇ = 0, ω̇ = 0 of eq. (1) solved for (α, δ);
* ``linearize.py``      a1..a7 of the small-perturbation model, eqs. (3)-(6);
* ``schedule.py``       a1..a7 and b0 = a4 (the ESO gain of eq. 15) at the feature times of the
  paper's Table 1 along the nominal trajectory (:class:`DesignConfig`), exported as the
  observer's :class:`hsv_msgs_py.b0.B0Config`;
* ``initial.py``        the scenario's initial condition and the plant state it gives at t = 0
  (trimmed for the plant's own mass and inertia);
* ``tuning.py``, ``tuning_kernels.py``  GA re-tuning of the ADRC gains (paper section 4) on the
  linearised model with the same ESO and law kernels (``hsv-tune-adrc``);
* ``cli.py``            ``hsv-trim``.

Modules are imported on demand; importing the package itself loads nothing heavy.
"""
