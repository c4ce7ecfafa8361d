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
(``gains``): ``'paper'`` Table 1 (the default: the paper's comparison), ``'tuned'`` (our
re-tuning on the linearised model per feature point, :mod:`hsv_design.tuning`), ``'retuned'``
(constant kp, kd tuned by ``hsv-tune`` on the nonlinear loop over dispersed draws,
gains/retuned_adrc.yaml), ``'constant'`` (the scalars ``kp_ps2``, ``kd_ps`` of this section at
every time: the parameterisation the generic tuner searches) or a path to a YAML table. Every
option is a table for the same eq. 36 kernel (a constant one has one feature point).
"""
from __future__ import annotations

import dataclasses
import functools

from hsv_controller import kernels as K
from hsv_controller.gains import SHIPPED_TABLES, GainTable, constant_table, load_gain_table
from hsv_controller.kernels import AdrcOutput, AdrcParams
from hsv_controller.law import ControlLaw
from hsv_msgs_py.config import ConfigError, param, validate
from hsv_msgs_py.kernels import as_float_array

__all__ = ['AdrcConfig', 'AdrcOutput', 'AdrcParams', 'compile_adrc', 'adrc_command',
           'load_adrc_gains', 'LAW', 'ADRC_FIELDS']

ADRC_FIELDS = ('e_rad', 'e_dot_radps', 'kp_ps2', 'kd_ps', 'b0_radps2', 'fin_unsat_rad')
_UNITS = ('rad', 'rad/s', '1/s^2', '1/s', '1/s^2', 'rad')

_FORMS = {'standard': K.ADRC_STANDARD, 'printed': K.ADRC_PRINTED}
CONSTANT = 'constant'      # gains: kp_ps2, kd_ps of the section (the tuner's search space)


@dataclasses.dataclass(frozen=True)
class AdrcConfig:
    """ADRC baseline settings (YAML ``controller.adrc:``)."""

    form: str = param('standard', doc="'standard': (kp e + kd e_dot - f_hat)/b0; 'printed': "
                      'kp e + kd e_dot - f_hat as eq. (36) is printed',
                      choices=tuple(_FORMS))
    gains: str = param('paper', doc="gain table: 'paper' (Table 1), 'tuned' (GA on the "
                       "linearised model per feature point), 'retuned' (hsv-tune on the "
                       "nonlinear loop), 'constant' (kp_ps2, kd_ps below) or a path to a YAML "
                       'gain table (.yaml/.yml)')
    feedback: str = param('measured', doc="states feeding e, e_dot: 'measured' pitch and rate "
                          "or the ESO's 'estimated' x1_hat, x2_hat (recorded for the caller)",
                          choices=('measured', 'estimated'))
    # Defaults: the bandwidth parameterisation (Gao 2003) at wc = the ESO's 5 rad/s,
    # kp = wc^2, kd = 2 wc (critically damped s^2 + kd s + kp); upper bounds: kd T < 2 at
    # 100 Hz (the sampled double integrator's limit), kp = wn^2 for wn up to 100 rad/s.
    kp_ps2: float = param(25.0, unit='1/s^2', doc="kp of gains 'constant' (standard form: "
                          'closed loop s^2 + kd s + kp)', lo=0.0, lo_open=True, hi=1e4)
    kd_ps: float = param(10.0, unit='1/s', doc="kd of gains 'constant'", lo=0.0, lo_open=True,
                         hi=200.0)

    def __post_init__(self) -> None:
        validate(self)
        if (self.gains not in SHIPPED_TABLES and self.gains != CONSTANT
                and not self.gains.endswith(('.yaml', '.yml'))):
            raise ConfigError(f'gains = {self.gains!r} is not allowed: allowed '
                              + ', '.join(repr(k) for k in (*SHIPPED_TABLES, CONSTANT))
                              + ' or a path ending in .yaml/.yml')

    def keys_in_use(self) -> tuple[str, ...]:
        """kp_ps2 and kd_ps are read with gains 'constant' only (and shown only then)."""
        keys = ('gains', 'form', 'feedback')
        return keys + ('kp_ps2', 'kd_ps') if self.gains == CONSTANT else keys


def load_adrc_gains(cfg: AdrcConfig) -> GainTable:
    """The gain table named by ``cfg.gains`` (``'constant'``: kp_ps2, kd_ps at every time)."""
    if cfg.gains == CONSTANT:
        return constant_table(cfg.kp_ps2, cfg.kd_ps)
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


def pack_adrc(cfg: AdrcConfig, sample_time_s: float):
    """The law interface's parameter array: [form, estimated, n, times_s, kp, kd]
    (``kernels.ADRC_*``)."""
    import numpy as np
    p = _compiled(cfg.form, load_adrc_gains(cfg))
    return np.concatenate(([float(p.form), float(cfg.feedback == 'estimated'),
                            float(len(p.times_s))], p.times_s, p.kp, p.kd))


def describe(cfg: AdrcConfig) -> str:
    gains = (f'constant kp {cfg.kp_ps2:g}, kd {cfg.kd_ps:g}' if cfg.gains == CONSTANT
             else cfg.gains)
    return f'adrc (eq. 36 {cfg.form} form, gains {gains}, feedback {cfg.feedback})'


LAW = ControlLaw(name='adrc', config=AdrcConfig, step=K.adrc_step,
                 internals=tuple(zip(ADRC_FIELDS, _UNITS)), pack=pack_adrc, describe=describe,
                 doc='ADRC baseline with time-scheduled gains, eq. (36)')
