"""The observer's compiled kernels: one sample of the discrete ESO of eq. (15) (ROS-free).

Plant seen by the observer (eq. 14): x1 = φ, x2 = φ̇, x3 = f, ``ẋ1 = x2, ẋ2 = x3 + b0 u``,
y = x1; u is the *applied* fin σ(δ)δ and b0 = a4 the input gain of the interval. The gains
L of each discrete form are computed once in Python (:func:`hsv_eso.eso.eso_gains`); the
forms and their poles are derived in :mod:`hsv_eso.eso`.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from hsv_msgs_py.kernels import njit

FORM_ZOH_CURRENT = 0   # exact ZOH model, current observer: poles e^(−ωo T) for any T
FORM_EULER = 1         # forward Euler of (15): poles 1 − ωo T

INIT_ZERO = 0          # x̂(t0) = x_hat0 (paper: 0)
INIT_MEASUREMENT = 1   # x̂1 = y0, x̂2 = measured rate, f̂ = 0

STATUS_OK = 0
STATUS_INPUT_NOT_FINITE = 1


class EsoGains(NamedTuple):
    """Per-(ωo, T) constants of one discrete form.

    zoh_current: ``l1, l2, l3`` are the corrector gains L [-, 1/s, 1/s²]; euler: T·(3ωo, 3ωo²,
    ωo³) [-, 1/s, 1/s²].
    """

    form: int
    bandwidth_radps: float
    sample_time_s: float
    half_t2_s2: float
    l1: float
    l2: float
    l3: float


class EsoState(NamedTuple):
    """Observer state at t_k. ``u_applied_rad`` is the input that acted over [t_k−1, t_k]
    (0 at k = 0), ``y_rad`` the last measurement, ``k`` the updates since :func:`eso_init`."""

    x1_hat_rad: float
    x2_hat_radps: float
    f_hat_radps2: float
    u_applied_rad: float
    y_rad: float
    k: int


@njit
def eso_init(init_mode, x1_hat0, x2_hat0, f_hat0, y0_rad, rate0_radps):
    """Estimate at t_0 from the first measurement y_0 (and rate, for INIT_MEASUREMENT)."""
    if init_mode == INIT_MEASUREMENT:
        return EsoState(y0_rad, rate0_radps, 0.0, 0.0, y0_rad, 0)
    return EsoState(x1_hat0, x2_hat0, f_hat0, 0.0, y0_rad, 0)


@njit
def eso_step(g, s, y_rad, u_applied_rad, b0):
    """(state at t_k, status): one sample of (15) with y_k, the applied input over
    [t_k−1, t_k] and its b0 [1/s²]. A non-finite input leaves the state unchanged (status 1)."""
    if not math.isfinite(y_rad + u_applied_rad + b0):
        return s, STATUS_INPUT_NOT_FINITE
    x1, x2, x3 = s.x1_hat_rad, s.x2_hat_radps, s.f_hat_radps2
    t = g.sample_time_s
    acc = x3 + b0 * u_applied_rad            # x̂3 + b0 u: modelled acceleration over the interval
    if g.form == FORM_ZOH_CURRENT:
        p1 = x1 + t * x2 + g.half_t2_s2 * acc  # predictor Φ x̂ + Γ u
        p2 = x2 + t * acc
        r = y_rad - p1                         # innovation y_k − x̂⁻1
        return EsoState(p1 + g.l1 * r, p2 + g.l2 * r, x3 + g.l3 * r, u_applied_rad, y_rad,
                        s.k + 1), STATUS_OK
    e1 = x1 - s.y_rad                          # forward Euler of (15): x̂1 − y at t_k−1
    return EsoState(x1 + t * x2 - g.l1 * e1, x2 + t * acc - g.l2 * e1, x3 - g.l3 * e1,
                    u_applied_rad, y_rad, s.k + 1), STATUS_OK
