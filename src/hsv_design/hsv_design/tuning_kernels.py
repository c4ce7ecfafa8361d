"""The tuner's compiled kernels: GA re-tuning of the ADRC gains (paper section 4) on the step
response of the loop on the linearised, exactly discretised model (:mod:`hsv_design.tuning`),
with the same ESO kernel (:mod:`hsv_eso.kernels`, eq. 15) and the same law
(:func:`hsv_controller.kernels.adrc_law`, eq. 36) as the real loop (ROS-free).

* :func:`tuning_loop_step`: one sample of the tuner's loop (ESO update, standard ADRC law, fin
  limit, exact ZOH step of the linear model);
* :func:`tuning_step_metrics`: ITAE, overshoot and saturated time of a plain pitch step;
* :func:`tuning_costs`: the cost of every (kp, kd) of a population in one call.
"""
from __future__ import annotations

import math

import numpy as np

from hsv_controller import kernels as CK
from hsv_eso import kernels as EK
from hsv_msgs_py.kernels import njit


@njit
def tuning_loop_step(phi, gam, eso_gains, b0, kp, kd, ref_rad, x1, x2, x3, eso, u_prev, first,
                     limit_rad):
    """One sample of the tuner's loop: the ESO update with y_k and the fin applied over the
    last interval, the standard ADRC law (measured feedback), the fin limit and the exact ZOH
    step of the linear model (Φ row-major 9, Γ 3). Returns (x1, x2, x3, eso, u, u_cmd)."""
    if first:
        eso = EK.eso_init(EK.INIT_ZERO, 0.0, 0.0, 0.0, x1, 0.0)
    else:
        eso, _st = EK.eso_step(eso_gains, eso, x1, u_prev, b0)
    u_cmd = CK.adrc_law(CK.ADRC_STANDARD, kp, kd, ref_rad - x1, -x2, eso.f_hat_radps2, b0)
    u = limit_rad if u_cmd > limit_rad else (-limit_rad if u_cmd < -limit_rad else u_cmd)
    n1 = phi[0] * x1 + phi[1] * x2 + phi[2] * x3 + gam[0] * u
    n2 = phi[3] * x1 + phi[4] * x2 + phi[5] * x3 + gam[1] * u
    n3 = phi[6] * x1 + phi[7] * x2 + phi[8] * x3 + gam[2] * u
    return n1, n2, n3, eso, u, u_cmd


@njit
def tuning_step_metrics(phi, gam, eso_gains, b0, limit_rad, step_rad, sample_time_s, n_steps,
                        diverged_ratio, kp, kd):
    """(ITAE [s²], overshoot, saturated time [s], diverged, diverged_at) of a plain pitch step
    with gains (kp, kd); see hsv_design.tuning for the definitions."""
    inv_step = 1.0 / step_rad
    t = sample_time_s
    bound = diverged_ratio * step_rad
    x1 = x2 = x3 = 0.0
    eso = EK.EsoState(0.0, 0.0, 0.0, 0.0, 0.0, 0)
    u = 0.0
    itae = 0.0
    peak = 0.0
    n_sat = 0
    for k in range(n_steps + 1):
        if not abs(x1) <= bound:          # also catches NaN
            return math.inf, math.inf, n_sat * t, True, k
        itae += k * abs(step_rad - x1)
        if x1 > peak:
            peak = x1
        if k == n_steps:
            break
        x1, x2, x3, eso, u, u_cmd = tuning_loop_step(phi, gam, eso_gains, b0, kp, kd, step_rad,
                                                     x1, x2, x3, eso, u, k == 0, limit_rad)
        if abs(u_cmd) > limit_rad:
            n_sat += 1
    return itae * t * t * inv_step, peak * inv_step - 1.0, n_sat * t, False, n_steps


@njit
def tuning_costs(phi, gam, eso_gains, b0, limit_rad, step_rad, sample_time_s, n_steps,
                 diverged_ratio, diverged_cost, os_allow, w_os, w_sat, kp, kd):
    """J = ITAE + w_os max(0, OS − OS_allow) + w_sat T_sat for each (kp[i], kd[i]) (diverged:
    diverged_cost (2 − k/N)): a whole population of the optimiser in one call."""
    out = np.empty(kp.shape[0])
    for i in range(kp.shape[0]):
        itae, os_, sat, div, at = tuning_step_metrics(phi, gam, eso_gains, b0, limit_rad,
                                                      step_rad, sample_time_s, n_steps,
                                                      diverged_ratio, kp[i], kd[i])
        if div:
            out[i] = diverged_cost * (2.0 - at / n_steps)
        else:
            excess = os_ - os_allow
            out[i] = itae + w_os * (excess if excess > 0.0 else 0.0) + w_sat * sat
    return out
