"""ADRC baseline pitch law, eq. (36) of the paper, with time-scheduled gains (ROS-free).

Two forms (``AdrcConfig.form``; say which one runs):

* ``'standard'`` (default), the standard linear ADRC law (Gao 2003)::

      δz = (kp e + kd ė − f̂) / b0,     e = φr − x1,  ė = φ̇r − x2

  With the ESO's f̂ ≈ f and b0 = a4 the loop becomes ẍ1 ≈ kp e + kd ė: the closed loop
  s² + kd s + kp, so kp [1/s²] and kd [1/s] are pole-placement gains.
* ``'printed'``, eq. (36) as printed: ``δz = kp e + kd ė − f̂``. It has no 1/a4, so f̂ [rad/s²]
  is subtracted from a fin angle [rad]: dimensionally mixed, and it cancels the disturbance
  only when a4 = 1 s⁻². Offered to reproduce the text literally.

x1, x2 are measured pitch and rate or the ESO's x̂1, x̂2 (``feedback``, recorded for the
caller); f̂ = x̂3 of the ESO (15). The gains come from a :class:`~hsv_controller.gains.GainTable`
(``gains``: ``'paper'`` Table 1, ``'tuned'`` our GA re-tuning, or a path to a YAML table).
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

from hsv_msgs_py.config import ConfigError, param, validate

from hsv_controller.gains import SHIPPED_TABLES, GainTable, load_gain_table

__all__ = ['AdrcConfig', 'AdrcOutput', 'adrc_command', 'adrc_law', 'load_adrc_gains']


@dataclasses.dataclass(frozen=True)
class AdrcConfig:
    """ADRC baseline settings (YAML ``controller.adrc:``)."""

    form: str = param('standard', doc="'standard': (kp e + kd e_dot - f_hat)/b0; 'printed': "
                      'kp e + kd e_dot - f_hat as eq. (36) is printed',
                      choices=('standard', 'printed'))
    gains: str = param('paper', doc="gain table: 'paper' (Table 1), 'tuned' (GA on our model) "
                       'or a path to a YAML gain table (.yaml/.yml)')
    feedback: str = param('measured', doc="states feeding e, e_dot: 'measured' pitch and rate "
                          "or the ESO's 'estimated' x1_hat, x2_hat (recorded for the caller)",
                          choices=('measured', 'estimated'))

    def __post_init__(self) -> None:
        validate(self)
        if self.gains not in SHIPPED_TABLES and not self.gains.endswith(('.yaml', '.yml')):
            raise ConfigError(f'gains = {self.gains!r} is not allowed: allowed '
                              + ', '.join(repr(k) for k in SHIPPED_TABLES)
                              + ' or a path ending in .yaml/.yml')


class AdrcOutput(NamedTuple):
    """One evaluation of eq. (36). ``fin_cmd_rad`` is unsaturated δz."""

    fin_cmd_rad: float   # δz before the ±limit
    e_rad: float         # φr − x1
    e_dot_radps: float   # φ̇r − x2
    kp: float            # scheduled gain at t
    kd: float            # scheduled gain at t


def load_adrc_gains(cfg: AdrcConfig) -> GainTable:
    """The gain table named by ``cfg.gains``."""
    return load_gain_table(cfg.gains)


def adrc_law(form: str, kp: float, kd: float, e: float, e_dot: float, f_hat: float,
             b0: float) -> float:
    """δz of eq. (36): 'standard' (kp e + kd ė − f̂)/b0 or 'printed' kp e + kd ė − f̂."""
    if form == 'standard':
        return (kp * e + kd * e_dot - f_hat) / b0
    return kp * e + kd * e_dot - f_hat


def adrc_command(cfg_form: str | AdrcConfig, table: GainTable, t_s: float, phi_r: float,
                 phi_r_dot: float, x1: float, x2: float, f_hat: float,
                 b0: float) -> AdrcOutput:
    """Scheduled ADRC command at time ``t_s`` (gains from ``table.at(t_s)``), eq. (36).

    ``cfg_form`` is the form string or an :class:`AdrcConfig`. Angles rad, rates rad/s, f_hat
    rad/s², b0 = a4 [1/s²]. Positive e (reference above pitch) gives a nose-up command.
    """
    form = cfg_form if isinstance(cfg_form, str) else cfg_form.form
    if form != 'standard' and form != 'printed':
        raise ConfigError(f'ADRC form {form!r} is not allowed: allowed one of '
                          "'standard', 'printed'")
    kp, kd = table.at(t_s)
    e = phi_r - x1
    e_dot = phi_r_dot - x2
    return AdrcOutput(adrc_law(form, kp, kd, e, e_dot, f_hat, b0), e, e_dot, kp, kd)
