"""ESO-based sliding-mode pitch law with a boundary layer (ROS-free), shipped through the law
interface (:mod:`hsv_controller.law`) exactly as a user's law is.

With the tracking error e = φ_r − x1, ė = φ̇_r − x2 and the sliding surface s = ė + λ e::

    δz = (φ̈_r + λ ė − f̂ + k sat(s/Φ)) / b0

(kernel :func:`hsv_controller.kernels.sliding_mode_command`). The ESO's f̂ cancels the lumped
disturbance (the paper's eq. 15 estimate, as in its ADRC baseline), the switching term
k sign(s) of classic sliding-mode control (the robust-control works the paper cites as
refs. 1, 10, 12, 13) is smoothed by the boundary layer |s| ≤ Φ of Slotine & Li, *Applied
Nonlinear Control* (1991), ch. 7.2, so the fin does not chatter at the sample rate. Outside
the layer ṡ = −k sign(s) + (f − f̂): s reaches the layer in finite time when k > |f − f̂|;
inside it the loop is linear, ṡ = −(k/Φ) s, and on s = 0 the error decays as e^{−λ t}.
docs/control.md ("Sliding mode") gives the parameters' ranges and how their defaults were
tuned (``hsv-tune``, :mod:`hsv_studies.tune`).
"""
from __future__ import annotations

import dataclasses

from hsv_controller import kernels as K
from hsv_controller.law import ControlLaw, pack_fields
from hsv_msgs_py.config import param, validate

__all__ = ['SlidingModeConfig', 'LAW', 'SLIDING_MODE_FIELDS']

SLIDING_MODE_FIELDS = ('e_rad', 'e_dot_radps', 'surface_radps', 'sat_surface', 'b0_radps2',
                       'fin_unsat_rad')
_UNITS = ('rad', 'rad/s', 'rad/s', '-', '1/s^2', 'rad')


@dataclasses.dataclass(frozen=True)
class SlidingModeConfig:
    """Sliding-mode gains (YAML ``controller.sliding_mode:``; field order = kernels.SM_*).

    The defaults are the tuner's result (gains/tuned_sliding_mode.yaml, docs/control.md,
    "Sliding mode"), made by::

        hsv-tune --law sliding_mode --params lambda_ps,k_radps2,phi_radps \\
            --bounds 0.5:20,0.01:10,0.001:1 --dispersion wide --maxiter 40 \\
            --out src/hsv_controller/hsv_controller/gains/tuned_sliding_mode.yaml

    (16 draws of the ``wide`` dispersion, with its 0.01° pitch noise, on the disturbed
    scenario, seed 1. Tuned on the noise-free ``paper`` draws the optimum puts lambda on its
    bound 20 with Phi 0.0055, and drives the fin with the sensor noise at about 1450 deg/s;
    docs/tuning.md.)
    """

    lambda_ps: float = param(3.6935000233272426, unit='1/s', doc='surface slope lambda: s = '
                             'e_dot + lambda e, the error decays as exp(-lambda t) on s = 0',
                             lo=0.0, lo_open=True, hi=100.0)
    k_radps2: float = param(3.3199912447017175, unit='rad/s^2', doc='switching gain k: '
                            'reaching the layer needs k > |f - f_hat|', lo=0.0, hi=1e4)
    phi_radps: float = param(0.22278660103321407, unit='rad/s', doc='boundary-layer half '
                             'width Phi of sat(s/Phi); inside it the surface decays at k/Phi',
                             lo=0.0, lo_open=True, hi=100.0)
    feedback: str = param('measured', doc="states feeding e, e_dot: 'measured' pitch and rate "
                          "or the ESO's 'estimated' x1_hat, x2_hat",
                          choices=('measured', 'estimated'))

    def __post_init__(self) -> None:
        validate(self)


def describe(cfg: SlidingModeConfig) -> str:
    return (f'sliding_mode (lambda {cfg.lambda_ps:g} 1/s, k {cfg.k_radps2:g} rad/s^2, '
            f'Phi {cfg.phi_radps:g} rad/s, feedback {cfg.feedback})')


LAW = ControlLaw(name='sliding_mode', config=SlidingModeConfig, step=K.sliding_mode_step,
                 internals=tuple(zip(SLIDING_MODE_FIELDS, _UNITS)), pack=pack_fields,
                 describe=describe, doc='ESO-based sliding mode with a boundary layer')
