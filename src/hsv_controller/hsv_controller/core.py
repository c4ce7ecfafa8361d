"""The controller step both the ROS controller node and the offline runner call (ROS-free).

One plumbing, two laws: adaptive backstepping, eqs. (21)-(26) (:mod:`hsv_controller.backstepping`)
or the ADRC baseline, eq. (36) (:mod:`hsv_controller.adrc`). Per sample t_k the core takes the
reference, the measurement and the ESO estimate stamped t_k and returns the fin command for
[t_k, t_k+1] (unsaturated: the plant applies σ(δ)δ, eq. 9) and the law's internals, both as the
serialized messages of the topic contract.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, validate

from hsv_controller.adrc import AdrcConfig, adrc_command, load_adrc_gains
from hsv_controller.backstepping import (BacksteppingConfig, backstepping_command,
                                         backstepping_init, backstepping_update)

LAWS = ('backstepping', 'adrc')

# Named-vector fields of hsv/controller/internals, per law (units in the names).
BACKSTEPPING_FIELDS = ('e1_rad', 'e2_radps', 'chi1_radps', 'chi1_dot_radps2', 'eta_hat_radps2',
                       'gamma_hat', 'adaptive_rad', 'linear_rad', 'b0_radps2', 'fin_unsat_rad')
ADRC_FIELDS = ('e_rad', 'e_dot_radps', 'kp_ps2', 'kd_ps', 'b0_radps2', 'fin_unsat_rad')


@dataclasses.dataclass(frozen=True)
class ControllerNodeConfig:
    """What the controller node needs (ROS parameters of node ``controller``)."""

    sample_rate_hz: float = param(100.0, unit='Hz', doc='loop sample rate', lo=1.0, hi=1e4)
    law: str = param('backstepping', doc='control law', choices=LAWS)
    backstepping: BacksteppingConfig = param(BacksteppingConfig(), doc='eqs. (21)-(26)')
    adrc: AdrcConfig = param(AdrcConfig(), doc='eq. (36)')

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz)


class ControllerOutput(NamedTuple):
    fin_cmd_rad: float
    fin_cmd_raw: bytes
    internals: tuple[float, ...]
    internals_raw: bytes


class ControllerCore:
    """Stateful controller step; call :meth:`on_sample` once per sample, in order."""

    def __init__(self, cfg: ControllerNodeConfig) -> None:
        self.cfg = cfg
        self.sample_time_s = T.seconds(T.sample_time_ns(cfg.sample_rate_hz))
        if cfg.law == 'backstepping':
            self.fields = BACKSTEPPING_FIELDS
            self.feedback = cfg.backstepping.feedback
            self._state = backstepping_init(cfg.backstepping)
        else:
            self.fields = ADRC_FIELDS
            self.feedback = cfg.adrc.feedback
            self._table = load_adrc_gains(cfg.adrc)
        self._codec = T.JointStateCodec(self.fields, len(self.fields))

    def describe(self) -> str:
        """Which law and variant runs (printed in every output)."""
        if self.cfg.law == 'backstepping':
            return (f'backstepping (eq. 25 {self.cfg.backstepping.law}, feedback '
                    f'{self.feedback}, projection {"on" if self.cfg.backstepping.projection else "off"})')
        return (f'adrc (eq. 36 {self.cfg.adrc.form} form, gains {self.cfg.adrc.gains}, feedback '
                f'{self.feedback})')

    def on_sample(self, t_ns: int, phi_r: float, phi_r_dot: float, phi_r_ddot: float,
                  pitch_rad: float, rate_radps: float, x1_hat: float, x2_hat: float,
                  f_hat: float, b0: float) -> ControllerOutput:
        if self.feedback == 'measured':
            x1, x2 = pitch_rad, rate_radps
        else:
            x1, x2 = x1_hat, x2_hat
        if self.cfg.law == 'backstepping':
            bs = self.cfg.backstepping
            out = backstepping_command(bs, self._state, phi_r, phi_r_dot, phi_r_ddot, x1, x2,
                                       f_hat, b0)
            values = (out.e1_rad, out.e2_radps, out.chi1_radps, out.chi1_dot_radps2,
                      self._state.eta_hat, self._state.gamma_hat, out.adaptive_rad,
                      out.linear_rad, b0, out.fin_cmd_rad)
            self._state = backstepping_update(bs, self._state, out, self.sample_time_s)
            fin = out.fin_cmd_rad
        else:
            out = adrc_command(self.cfg.adrc.form, self._table, T.seconds(t_ns), phi_r,
                               phi_r_dot, x1, x2, f_hat, b0)
            values = (out.e_rad, out.e_dot_radps, out.kp, out.kd, b0, out.fin_cmd_rad)
            fin = out.fin_cmd_rad
        return ControllerOutput(fin, T.FIN_CMD_CODEC.encode(t_ns, (fin,)), values,
                                self._codec.encode(t_ns, values))
