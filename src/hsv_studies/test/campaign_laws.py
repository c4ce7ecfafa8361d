"""Two laws of the studies' tests, given to the engines as ``module.path:NAME`` (this directory
on the Python path): ``campaign_laws:PID`` and ``campaign_laws:NAN_LAW``.

``PID``: a PID law on b0 with the ESO's f̂ cancelled, written as a user would write one (the
law interface's ``law_kernel`` and ``pack_fields``), with state (the integral of e) so that a
campaign shows that each run starts from the law's ``init``::

    δz = (φ̈_r + kp e + kd ė + ki ∫e dt − f̂) / b0,   e = φ_r − φ,  ė = φ̇_r − ω (measured)

``NAN_LAW``: the same law, returning NaN from ``t_nan_s`` on (a law that breaks at run time).
Internals are named without units in the names: their units are the declared pairs.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from hsv_controller.law import ControlLaw, law_kernel, pack_fields
from hsv_msgs_py.config import param, validate
from hsv_msgs_py.kernels import njit

INTERNALS = (('e', 'rad'), ('e_dot', 'rad/s'), ('e_int', 'rad s'), ('fin', 'rad'))


@dataclasses.dataclass(frozen=True)
class PidConfig:
    kp_ps2: float = param(16.0, unit='1/s^2', doc='proportional gain', lo=0.0, hi=1e4)
    kd_ps: float = param(8.0, unit='1/s', doc='derivative gain', lo=0.0, hi=1e3)
    ki_ps3: float = param(2.0, unit='1/s^3', doc='integral gain', lo=0.0, hi=1e4)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class NanConfig:
    kp_ps2: float = param(16.0, unit='1/s^2', doc='proportional gain', lo=0.0, hi=1e4)
    kd_ps: float = param(8.0, unit='1/s', doc='derivative gain', lo=0.0, hi=1e3)
    ki_ps3: float = param(2.0, unit='1/s^3', doc='integral gain', lo=0.0, hi=1e4)
    t_nan_s: float = param(1.0, unit='s', doc='the command is NaN from this time on', lo=0.0,
                           hi=1e6)

    def __post_init__(self) -> None:
        validate(self)


def _init(cfg) -> np.ndarray:
    return np.zeros(1)                       # ∫e dt


@njit
def _pid(p, s, u, out):
    e = u.phi_r_rad - u.pitch_rad
    e_dot = u.phi_r_dot_radps - u.rate_radps
    s[0] += e * u.sample_time_s
    fin = (u.phi_r_ddot_radps2 + p[0] * e + p[1] * e_dot + p[2] * s[0]
           - u.f_hat_radps2) / u.b0_radps2
    out[0], out[1], out[2], out[3] = e, e_dot, s[0], fin
    return fin


@law_kernel
def pid_step(p, s, u, out):
    return _pid(p, s, u, out)


@law_kernel
def nan_step(p, s, u, out):
    fin = _pid(p, s, u, out)
    return np.nan if u.t_s >= p[3] else fin


PID = ControlLaw(name='campaign_pid', config=PidConfig, step=pid_step, internals=INTERNALS,
                 init=_init, pack=pack_fields, doc='test PID law on b0')
NAN_LAW = ControlLaw(name='campaign_nan', config=NanConfig, step=nan_step, internals=INTERNALS,
                     init=_init, pack=pack_fields, doc='test law returning NaN from t_nan_s')
NOT_A_LAW = PidConfig()
