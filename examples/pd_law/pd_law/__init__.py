"""pd_example: a PD pitch law on the ESO's control gain b0, packaged from outside the project.

With the tracking error e = φ_r − φ and ė = φ̇_r − ω on the measured pitch φ and rate ω::

    δz = (kp e + kd ė − f̂) / b0          (compensate_f_hat true, the default)
    δz = (kp e + kd ė) / b0               (compensate_f_hat false)

b0 = a4 is the control gain the ESO uses and f̂ its estimate of the lumped disturbance, so with
f̂ ≈ f the error obeys ë + kd ė + kp e ≈ φ̈_r: a second-order loop of natural frequency
√kp and damping kd / (2 √kp) (the defaults: 7.75 rad/s, 0.77). Without f̂ the law is a plain
PD whose steady error under a disturbance f is f / kp.

It uses only the law interface (hsv_controller.law) and the configuration machinery
(hsv_msgs_py.config) of the project; README.md beside this package shows how to run it.
"""
from __future__ import annotations

import dataclasses

from hsv_controller.law import ControlLaw, law_kernel
from hsv_msgs_py.config import param, validate

__all__ = ['PdConfig', 'pd_step', 'LAW', 'INTERNALS']


@dataclasses.dataclass(frozen=True)
class PdConfig:
    """The law's parameters: scenario section ``controller.pd_example``, ``--set
    controller.pd_example.kp_ps2=80``, ROS parameters ``pd_example.*`` of the controller node.
    Field order is the kernel's parameter array (hsv_controller.law.pack_fields)."""

    kp_ps2: float = param(60.0, unit='1/s^2', doc='proportional gain kp on e = phi_r - phi '
                          '(natural frequency sqrt(kp))', lo=0.0, lo_open=True, hi=1e4)
    kd_ps: float = param(12.0, unit='1/s', doc='derivative gain kd on e_dot = phi_r_dot - '
                         'omega (damping kd / (2 sqrt(kp)))', lo=0.0, hi=1e3)
    compensate_f_hat: bool = param(True, doc="subtract the ESO's disturbance estimate f_hat "
                                   'before dividing by b0')

    def __post_init__(self) -> None:
        validate(self)          # ranges: one ConfigError line naming the key


# The kernel's parameter array: pack_fields(PdConfig) in field order, the bool as 0/1.
KP, KD, COMPENSATE = 0, 1, 2

# The internals, recorded on hsv/controller/internals and shown by inspect and compare.
INTERNALS = (('e_rad', 'rad'), ('e_dot_radps', 'rad/s'), ('f_hat_radps2', 'rad/s^2'),
             ('b0_radps2', '1/s^2'), ('fin_unsat_rad', 'rad'))


@law_kernel
def pd_step(p, s, u, out):
    """One sample: δz for [t_k, t_k+1] (unsaturated), internals written to ``out``.

    ``p`` the packed PdConfig, ``s`` the (empty) state, ``u`` hsv_controller.law.LawInputs."""
    e = u.phi_r_rad - u.pitch_rad
    e_dot = u.phi_r_dot_radps - u.rate_radps
    f_hat = u.f_hat_radps2 if p[COMPENSATE] != 0.0 else 0.0
    fin = (p[KP] * e + p[KD] * e_dot - f_hat) / u.b0_radps2
    out[0], out[1], out[2], out[3], out[4] = e, e_dot, f_hat, u.b0_radps2, fin
    return fin


def describe(cfg: PdConfig) -> str:
    """The one line every output prints for the law."""
    comp = ' - f_hat' if cfg.compensate_f_hat else ''
    return (f'pd_example ((kp e + kd e_dot{comp}) / b0, kp {cfg.kp_ps2:g} 1/s^2, '
            f'kd {cfg.kd_ps:g} 1/s)')


LAW = ControlLaw(name='pd_example', config=PdConfig, step=pd_step, internals=INTERNALS,
                 describe=describe, doc='example PD law on b0 (examples/pd_law)')
