"""The controller step the ROS controller node calls (ROS-free): kernel calls in, values out.

One plumbing, two laws: adaptive backstepping, eqs. (21)-(26), or the ADRC baseline, eq. (36)
(:mod:`hsv_controller.kernels`). Per sample t_k the core takes the reference, the measurement
and the ESO estimate stamped t_k and returns the fin command for [t_k, t_k+1] (unsaturated:
the plant applies σ(δ)δ, eq. 9) and the law's internals (:data:`BACKSTEPPING_FIELDS` or
:data:`ADRC_FIELDS`, the named vector of ``hsv/controller/internals``).
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

from hsv_controller import kernels as K
from hsv_controller.adrc import AdrcConfig, compile_adrc, load_adrc_gains
from hsv_controller.backstepping import BacksteppingConfig, backstepping_init, compile_backstepping
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, sample_rate_param, validate

LAWS = ('backstepping', 'adrc')

# Named-vector fields of hsv/controller/internals, per law (units in the names).
BACKSTEPPING_FIELDS = ('e1_rad', 'e2_radps', 'chi1_radps', 'chi1_dot_radps2', 'eta_hat_radps2',
                       'gamma_hat', 'adaptive_rad', 'linear_rad', 'b0_radps2', 'fin_unsat_rad')
ADRC_FIELDS = ('e_rad', 'e_dot_radps', 'kp_ps2', 'kd_ps', 'b0_radps2', 'fin_unsat_rad')
INTERNALS_FIELDS = {'backstepping': BACKSTEPPING_FIELDS, 'adrc': ADRC_FIELDS}


@dataclasses.dataclass(frozen=True)
class ControllerNodeConfig:
    """What the controller node needs (ROS parameters of node ``controller``)."""

    sample_rate_hz: float = sample_rate_param()
    law: str = param('backstepping', doc='control law', choices=LAWS)
    backstepping: BacksteppingConfig = param(BacksteppingConfig(), doc='eqs. (21)-(26)')
    adrc: AdrcConfig = param(AdrcConfig(), doc='eq. (36)')
    unrecorded_topics: str = param('', doc=T.UNRECORDED_DOC)

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz)

    def keys_in_use(self) -> tuple[str, ...]:
        """Only the chosen law's section is read (and shown)."""
        return ('sample_rate_hz', 'law', self.law, 'unrecorded_topics')


def describe_law(cfg: ControllerNodeConfig) -> str:
    """Which law and variant runs (printed in every output)."""
    if cfg.law == 'backstepping':
        b = cfg.backstepping
        return (f'backstepping (eq. 25 {b.law}, feedback {b.feedback}, projection '
                f'{"on" if b.projection else "off"})')
    a = cfg.adrc
    return f'adrc (eq. 36 {a.form} form, gains {a.gains}, feedback {a.feedback})'


class ControllerOutput(NamedTuple):
    fin_cmd_rad: float                 # δz for [t_k, t_k+1], unsaturated
    internals: tuple[float, ...]       # the law's named-vector values at t_k


class ControllerCore:
    """Stateful controller step; call :meth:`on_sample` once per sample, in order."""

    def __init__(self, cfg: ControllerNodeConfig) -> None:
        self.cfg = cfg
        self.sample_time_s = T.seconds(T.sample_time_ns(cfg.sample_rate_hz))
        self.fields = INTERNALS_FIELDS[cfg.law]
        self.backstepping = cfg.law == 'backstepping'
        if self.backstepping:
            self.feedback = cfg.backstepping.feedback
            self._params = compile_backstepping(cfg.backstepping, self.sample_time_s)
            self._state = backstepping_init(cfg.backstepping)
        else:
            self.feedback = cfg.adrc.feedback
            self._params = compile_adrc(cfg.adrc.form, load_adrc_gains(cfg.adrc))
        self._estimated = self.feedback == 'estimated'

    def describe(self) -> str:
        return describe_law(self.cfg)

    def on_sample(self, t_ns: int, phi_r: float, phi_r_dot: float, phi_r_ddot: float,
                  pitch_rad: float, rate_radps: float, x1_hat: float, x2_hat: float,
                  f_hat: float, b0: float) -> ControllerOutput:
        x1, x2 = (x1_hat, x2_hat) if self._estimated else (pitch_rad, rate_radps)
        if self.backstepping:
            s = self._state
            out = K.backstepping_command(self._params, s, phi_r, phi_r_dot, phi_r_ddot, x1, x2,
                                         f_hat, b0)
            self._state = K.backstepping_update(self._params, s, out)
            return ControllerOutput(out.fin_cmd_rad, (
                out.e1_rad, out.e2_radps, out.chi1_radps, out.chi1_dot_radps2, s.eta_hat,
                s.gamma_hat, out.adaptive_rad, out.linear_rad, b0, out.fin_cmd_rad))
        out = K.adrc_command(self._params, T.seconds(t_ns), phi_r, phi_r_dot, x1, x2, f_hat, b0)
        return ControllerOutput(out.fin_cmd_rad, (out.e_rad, out.e_dot_radps, out.kp_ps2,
                                                  out.kd_ps, b0, out.fin_cmd_rad))
