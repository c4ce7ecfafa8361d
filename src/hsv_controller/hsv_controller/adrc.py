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
import functools

from hsv_controller import kernels as K
from hsv_controller.gains import SHIPPED_TABLES, GainTable, load_gain_table
from hsv_controller.kernels import AdrcOutput, AdrcParams
from hsv_msgs_py.config import ConfigError, param, validate
from hsv_msgs_py.kernels import as_float_array

__all__ = ['AdrcConfig', 'AdrcOutput', 'AdrcParams', 'compile_adrc', 'adrc_command',
           'load_adrc_gains']

_FORMS = {'standard': K.ADRC_STANDARD, 'printed': K.ADRC_PRINTED}


@dataclasses.dataclass(frozen=True)
class AdrcConfig:
    """ADRC baseline settings (YAML ``controller.adrc:``)."""

    form: str = param('standard', doc="'standard': (kp e + kd e_dot - f_hat)/b0; 'printed': "
                      'kp e + kd e_dot - f_hat as eq. (36) is printed',
                      choices=tuple(_FORMS))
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


def load_adrc_gains(cfg: AdrcConfig) -> GainTable:
    """The gain table named by ``cfg.gains``."""
    return load_gain_table(cfg.gains)


def compile_adrc(form: str, table: GainTable) -> AdrcParams:
    """The kernels' parameters: the form and the gain table as arrays."""
    if form not in _FORMS:
        raise ConfigError(f'ADRC form {form!r} is not allowed: allowed one of '
                          + ', '.join(repr(f) for f in _FORMS))
    return AdrcParams(_FORMS[form], as_float_array(table.times_s), as_float_array(table.kp),
                      as_float_array(table.kd))


@functools.lru_cache(maxsize=16)
def _compiled(form: str, table: GainTable) -> AdrcParams:
    return compile_adrc(form, table)


def adrc_command(cfg_form: str | AdrcConfig, table: GainTable, t_s: float, phi_r: float,
                 phi_r_dot: float, x1: float, x2: float, f_hat: float,
                 b0: float) -> AdrcOutput:
    """Scheduled ADRC command at time ``t_s``, eq. (36) (the kernel
    :func:`hsv_controller.kernels.adrc_command`). ``cfg_form`` is the form or an AdrcConfig."""
    form = cfg_form if isinstance(cfg_form, str) else cfg_form.form
    return K.adrc_command(_compiled(form, table), float(t_s), float(phi_r), float(phi_r_dot),
                          float(x1), float(x2), float(f_hat), float(b0))
