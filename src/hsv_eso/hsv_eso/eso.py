"""Third-order linear extended state observer, paper eq. (15), in discrete time (ROS-free).

Plant seen by the observer (paper eq. 14): x1 = φ, x2 = φ̇, x3 = f (total disturbance),
``ẋ1 = x2, ẋ2 = x3 + b0 u, ẋ3 = h``, measured y = x1. The continuous ESO (15)::

    dx̂1/dt = x̂2 − 3ωo (x̂1 − y)
    dx̂2/dt = x̂3 − 3ωo² (x̂1 − y) + b0 u
    dx̂3/dt =     − ωo³ (x̂1 − y)

has the triple pole s = −ωo (bandwidth parameterisation, Gao 2003). ``u`` is the **applied**
(saturated) fin σ(δz)δz, not the command, and ``b0 = a4`` [1/s²] is time-varying, given by the
caller at every step (docs/control.md, "The observer").

Discrete forms (:attr:`EsoConfig.form`), sample time T:

* ``'zoh_current'`` (default): exact zero-order-hold model of the 3-state chain,
  Φ = [[1, T, T²/2], [0, 1, T], [0, 0, 1]], Γ = b0 [T²/2, T, 0]ᵀ, as a *current* observer
  (Miklosovic, Radke & Gao, ACC 2006): predictor x̂⁻_k = Φ x̂_{k−1} + Γ u_{k−1}, corrector
  x̂_k = x̂⁻_k + L (y_k − x̂⁻_{1,k}). With β = e^{−ωo T}::

      l1 = 1 − β³,  l2 = 3 (1 − β)² (1 + β) / (2T),  l3 = (1 − β)³ / T²

  the error transition (I − L C) Φ has characteristic polynomial (z − β)³ for every ωo T > 0,
  so the observer is stable at any sample time. The estimate at t_k uses y_0 … y_k.
* ``'euler'``: forward Euler of (15) with the continuous gains (3ωo, 3ωo², ωo³), for
  comparison with the literature: x̂_k = x̂_{k−1} + T·(15)(x̂_{k−1}, y_{k−1}, u_{k−1}). Error
  transition I + T(A − L C), triple pole z = 1 − ωo T: stable only while ωo T < 2. The
  estimate at t_k uses y_0 … y_{k−1} (that is what forward Euler is), so the state keeps the
  last measurement.

The per-sample equations are the kernels of :mod:`hsv_eso.kernels`; this module computes the
gains once and gives the Python face with one-line errors.

Calling contract (no caller keeps u[k−1] by hand): :func:`eso_init` at the first measurement
y_0 (t_0) returns the estimate at t_0; then at every later sample t_k one call of
:func:`eso_update` (or the kernel :func:`eso_step`) with the measurement y_k and the
input that *acted* over [t_{k−1}, t_k] (the plant reports the applied fin with the
measurement) and the b0 that goes with that interval. The state records that input
(``u_applied_rad``), the last measurement and the step count k.

Initial estimate at t_0 (:attr:`EsoConfig.initial_estimate`):

* ``'zero'`` (paper: x̂(0) = 0): x̂(t_0) = ``x_hat0`` (default 0) exactly, with no k = 0
  correction (which would need T, and the paper states x̂(0) itself). The zoh-current form
  therefore never uses y_0 (its first correction is with y_1); the euler form uses y_0 in its
  first step, as forward Euler does.
* ``'measurement'``: x̂1 = y_0, x̂2 = the measured rate if given (else 0), x̂3 = 0. (A zoh
  k = 0 correction would not change this: its innovation y_0 − x̂1 is zero.)

What to expect (continuous (15), from the error equations (16)): f̂ = ωo³/(s + ωo)³ · f, so the
estimation error is f − f̂ = [1 − ωo³/(s + ωo)³] f = s(s² + 3ωo s + 3ωo²)/(s + ωo)³ · f, about
3w/ωo of a slow sinusoid (a lag of ~3/ωo s), zero for a constant f. At ωo = 5 rad/s the 0.5 rad/s
disturbance of the paper is estimated with an error of 30 % of its amplitude. The discrete
forms tend to this at rate O(ωo T) (src/hsv_eso/test/test_eso.py checks the exact discrete value).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from hsv_eso.kernels import (
    FORM_EULER,
    FORM_ZOH_CURRENT,
    INIT_MEASUREMENT,
    INIT_ZERO,
    STATUS_OK,
    EsoGains,
    EsoState,
    eso_step,
)
from hsv_eso.kernels import eso_init as _eso_init_kernel
from hsv_msgs_py.config import ConfigError, param, validate

__all__ = ['EsoConfig', 'EsoState', 'EsoGains', 'eso_gains', 'eso_init', 'eso_step',
           'eso_update', 'error_matrix', 'error_poles', 'design_pole', 'spectral_radius',
           'FORMS', 'form_code', 'init_code']

FORMS = ('zoh_current', 'euler')
_FORM_CODES = {'zoh_current': FORM_ZOH_CURRENT, 'euler': FORM_EULER}
_INIT_CODES = {'zero': INIT_ZERO, 'measurement': INIT_MEASUREMENT}


@dataclasses.dataclass(frozen=True)
class EsoConfig:
    """Extended state observer (YAML ``eso:``); paper values by default (ωo = 5, x̂(0) = 0)."""

    bandwidth_radps: float = param(5.0, unit='rad/s', doc='observer bandwidth omega_o of eq. '
                                   '(15): gains 3wo, 3wo^2, wo^3, triple pole at -wo', lo=0.0,
                                   lo_open=True, hi=1e4)
    form: str = param('zoh_current', doc="discrete form: 'zoh_current' (exact ZOH current "
                      "observer, poles exp(-wo T), stable for any T) or 'euler' (forward Euler "
                      'of (15), poles 1 - wo T, stable only for wo T < 2)', choices=FORMS)
    initial_estimate: str = param('zero', doc="'zero': start from x_hat0 (paper x_hat(0) = 0); "
                                  "'measurement': x1_hat = first pitch, x2_hat = first rate "
                                  '(if given, else 0), f_hat = 0',
                                  choices=('zero', 'measurement'))
    x_hat0: tuple[float, ...] = param((0.0, 0.0, 0.0), unit='rad, rad/s, rad/s^2',
                                      doc="prior [x1_hat, x2_hat, f_hat] at t0 for "
                                      "initial_estimate = 'zero'")

    def __post_init__(self) -> None:
        validate(self)
        if len(self.x_hat0) != 3:
            raise ConfigError(f'x_hat0 = {list(self.x_hat0)!r} has {len(self.x_hat0)} numbers: '
                              'expected 3 [x1_hat_rad, x2_hat_radps, f_hat_radps2]')


def form_code(config: EsoConfig) -> int:
    """The kernels' code of ``config.form``."""
    return _FORM_CODES[config.form]


def init_code(config: EsoConfig) -> int:
    """The kernels' code of ``config.initial_estimate``."""
    return _INIT_CODES[config.initial_estimate]


def _check_sample_time(sample_time_s: float) -> float:
    if not (math.isfinite(sample_time_s) and sample_time_s > 0.0):
        raise ValueError(f'sample_time_s = {sample_time_s!r} must be a finite time > 0 s')
    return float(sample_time_s)


@functools.lru_cache(maxsize=64)
def eso_gains(config: EsoConfig, sample_time_s: float) -> EsoGains:
    """Gains of ``config.form`` at sample time T (cached per (config, T))."""
    t = _check_sample_time(sample_time_s)
    wo = config.bandwidth_radps
    if config.form == 'zoh_current':
        # Miklosovic, Radke & Gao 2006: (I − LC)Φ has the triple pole β = exp(−ωo T).
        # expm1 keeps 1 − β accurate when ωo T is small.
        one_m_beta = -math.expm1(-wo * t)
        beta = 1.0 - one_m_beta
        l1 = -math.expm1(-3.0 * wo * t)
        l2 = 3.0 * one_m_beta ** 2 * (1.0 + beta) / (2.0 * t)
        l3 = one_m_beta ** 3 / (t * t)
    else:
        l1, l2, l3 = t * 3.0 * wo, t * 3.0 * wo * wo, t * wo ** 3
    return EsoGains(form_code(config), float(wo), t, 0.5 * t * t, l1, l2, l3)


def eso_init(config: EsoConfig, y0_rad: float, rate0_radps: float | None = None) -> EsoState:
    """Estimate at t_0 from the first measurement (see the module docstring)."""
    if not math.isfinite(y0_rad) or (rate0_radps is not None and not math.isfinite(rate0_radps)):
        raise ValueError(f'eso_init: y0_rad = {y0_rad!r}, rate0_radps = {rate0_radps!r} must be '
                         'finite')
    x1, x2, x3 = (float(v) for v in config.x_hat0)
    rate = 0.0 if rate0_radps is None else float(rate0_radps)
    return _eso_init_kernel(init_code(config), x1, x2, x3, float(y0_rad), rate)


def eso_update(config: EsoConfig, sample_time_s: float, state: EsoState, y_rad: float,
               u_applied_rad: float, b0: float) -> EsoState:
    """:func:`eso_step` with the cached :func:`eso_gains` of (config, T); raises ValueError on a
    non-finite input (one NaN would otherwise poison the estimate for good)."""
    new, status = eso_step(eso_gains(config, sample_time_s), state, float(y_rad),
                           float(u_applied_rad), float(b0))
    if status != STATUS_OK:
        raise ValueError(f'eso_step: non-finite input y_rad = {y_rad!r}, u_applied_rad = '
                         f'{u_applied_rad!r}, b0 = {b0!r}')
    return new


def error_matrix(config: EsoConfig, sample_time_s: float) -> np.ndarray:
    """3×3 transition of the estimation error e = x − x̂ (its homogeneous part).

    zoh_current: e_k = (I − L C) Φ e_{k−1} + (I − L C) w_k, with w_k the plant's departure from
    the ZOH model over the interval (zero while f is constant). euler: e_k = (I + T(A − L C))
    e_{k−1} + (Φ − I − T A) x_{k−1} + (Γ − T B b0) u + w_k; the middle terms are
    [T²/2 (f + b0 u), 0, 0], which only bias x̂2 by −T ÿ/2 in steady state.
    """
    g = eso_gains(config, sample_time_s)
    t = g.sample_time_s
    lc = np.outer([g.l1, g.l2, g.l3], [1.0, 0.0, 0.0])
    if g.form == FORM_ZOH_CURRENT:
        phi = np.array([[1.0, t, 0.5 * t * t], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
        return (np.eye(3) - lc) @ phi
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    return np.eye(3) + t * a - lc  # euler l's already carry the factor T


def error_poles(config: EsoConfig, sample_time_s: float) -> np.ndarray:
    """Eigenvalues of :func:`error_matrix`. A triple eigenvalue is ill-conditioned: expect
    errors ~ (machine eps)^(1/3) ≈ 6e-6; :func:`design_pole` gives the exact value."""
    return np.linalg.eigvals(error_matrix(config, sample_time_s))


def design_pole(config: EsoConfig, sample_time_s: float) -> float:
    """The triple error pole the form puts at: exp(−ωo T) (zoh_current) or 1 − ωo T (euler)."""
    wt = config.bandwidth_radps * _check_sample_time(sample_time_s)
    return math.exp(-wt) if config.form == 'zoh_current' else 1.0 - wt


def spectral_radius(config: EsoConfig, sample_time_s: float) -> float:
    """|design pole|: < 1 iff the observer's error dynamics are stable."""
    return abs(design_pole(config, sample_time_s))
