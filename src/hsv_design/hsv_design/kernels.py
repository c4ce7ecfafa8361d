"""The design's compiled kernels: the trim Newton iteration and the nominal trajectory of the
design schedule, on the plant's own equations (ROS-free).

They compose the math packages' kernels (:mod:`hsv_plant.kernels` for eq. (1) with the fits of
eq. (2), :mod:`hsv_reference.kernels` for φ_r(t)); plain floats, arrays and NamedTuples, SI
units and radians, a status code instead of an exception (the plant's status bits, plus
:data:`STATUS_NO_TRIM`). The Python layer is :mod:`hsv_design.trim` and
:mod:`hsv_design.schedule`.

* :func:`trim_newton`: θ̇ = 0, ω̇ = 0 of eq. (1) solved for (α, δ) by a 2×2 Newton iteration on
  the analytic partials;
* :func:`nominal_trajectory`: (V, θ, h) of the nominal vehicle flown with the pitch on the
  reference, classical RK4 (docs/model.md, "Design schedule").
"""
from __future__ import annotations

import math

import numpy as np

from hsv_msgs_py.kernels import njit
from hsv_plant import atmosphere_kernels as AK
from hsv_plant import kernels as PK
from hsv_reference.kernels import reference_sample

# Status bit of trim_newton (beside the plant's bits, which it passes on; 0 = ok).
STATUS_NO_TRIM = 16             # trim_newton did not converge


# ---------------------------------------------------------------------------------------------
# Trim


@njit
def trim_newton(p, altitude_m, speed_mps, flight_path_rad, alpha0_rad, fin0_rad,
                tolerance, max_iterations):
    """(α, δ, θ̇ residual, ω̇ residual, V̇, iterations, status): θ̇ = 0 and ω̇ = 0 of eq. (1)
    with ω = 0 and no M_gz, by Newton's method on the analytic partials of the fits.

    ``p`` must carry no disturbance and a fin limit wider than any trim (the Python layer
    passes ±90°). Iterates until the Newton step is below 1e-15 (relative), at most
    ``max_iterations`` times; for these fits (C_L linear in α, C_M affine in δ) that takes
    two or three. The status is STATUS_NO_TRIM if a residual stays above ``tolerance``.
    """
    alpha = alpha0_rad
    fin = fin0_rad
    h = altitude_m
    speed = speed_mps
    theta = flight_path_rad
    if not AK.altitude_in_table(h):
        return alpha, fin, math.nan, math.nan, math.nan, 0, PK.STATUS_ALTITUDE_RANGE
    q_s = p.half_area_m2 * AK.density_kgpm3(h) * speed * speed
    it = 0
    while it < max_iterations:
        it += 1
        d = PK.state_derivative(0.0, speed, theta, 0.0, theta + alpha, h, 0.0, fin, p)
        if d[6] != 0:
            return alpha, fin, math.nan, math.nan, math.nan, it, d[6]
        dcl, dcm_da, _dcm_dw, dcm_dd = PK.aero_partials(alpha, 0.0, speed, p.chord_m,
                                                        p.fin_slope_per_rad)
        j11 = q_s * dcl * p.inv_mass_per_kg / speed          # ∂θ̇/∂α (∂θ̇/∂δ = 0)
        j21 = q_s * p.chord_m * dcm_da * p.inv_inertia_per_kgm2
        j22 = q_s * p.chord_m * dcm_dd * p.inv_inertia_per_kgm2
        d_alpha = -d[1] / j11
        d_fin = -(d[2] + j21 * d_alpha) / j22
        alpha += d_alpha
        fin += d_fin
        if (abs(d_alpha) <= 1e-15 * max(1.0, abs(alpha))
                and abs(d_fin) <= 1e-15 * max(1.0, abs(fin))):
            break
    d = PK.state_derivative(0.0, speed, theta, 0.0, theta + alpha, h, 0.0, fin, p)
    if d[6] != 0:
        return alpha, fin, math.nan, math.nan, math.nan, it, d[6]
    status = PK.STATUS_OK if abs(d[1]) <= tolerance and abs(d[2]) <= tolerance \
        else STATUS_NO_TRIM
    return alpha, fin, d[1], d[2], d[0], it, status


# ---------------------------------------------------------------------------------------------
# The nominal trajectory of the design schedule (hsv_design.schedule)

NOMINAL_STEP_S = 0.01   # RK4 step of the nominal trajectory (the loop's sample period)


@njit(inline='always')
def _nominal_rhs(p, ref, t, speed, theta, h):
    """(V̇, θ̇, ḣ, status) of eq. (1) for the nominal vehicle flown with the pitch on the
    reference (α = φ_r − θ), the moment trimmed at that α (ω = 0, no M_gz)."""
    alpha = reference_sample(ref, t)[0] - theta
    fin = PK.moment_trim_fin_rad(alpha, 0.0, speed, p.chord_m, p.fin_slope_per_rad)
    d = PK.state_derivative(t, speed, theta, 0.0, theta + alpha, h, 0.0, fin, p)
    return d[0], d[1], d[4], d[6]


@njit
def nominal_trajectory(p, ref, speed_mps, theta_rad, altitude_m, times_s, step_s):
    """(V, θ, h) of the nominal trajectory at each of ``times_s`` (increasing, >= 0), from
    (V, θ, h) at t = 0: classical RK4 of ``step_s``, each interval's step shortened to land
    on its time. Returns (states (n, 3), status, t of the failing step)."""
    out = np.full((times_s.shape[0], 3), np.nan)
    t, v, th, h = 0.0, speed_mps, theta_rad, altitude_m
    for i in range(times_s.shape[0]):
        n = int(math.ceil((times_s[i] - t) / step_s - 1e-9))
        dt = (times_s[i] - t) / n if n > 0 else 0.0
        for j in range(n):
            ta = t + j * dt
            a1, b1, c1, s1 = _nominal_rhs(p, ref, ta, v, th, h)
            a2, b2, c2, s2 = _nominal_rhs(p, ref, ta + 0.5 * dt, v + 0.5 * dt * a1,
                                          th + 0.5 * dt * b1, h + 0.5 * dt * c1)
            a3, b3, c3, s3 = _nominal_rhs(p, ref, ta + 0.5 * dt, v + 0.5 * dt * a2,
                                          th + 0.5 * dt * b2, h + 0.5 * dt * c2)
            a4, b4, c4, s4 = _nominal_rhs(p, ref, ta + dt, v + dt * a3, th + dt * b3,
                                          h + dt * c3)
            status = s1 | s2 | s3 | s4
            if status != PK.STATUS_OK:
                return out, status, ta
            v += dt / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
            th += dt / 6.0 * (b1 + 2.0 * (b2 + b3) + b4)
            h += dt / 6.0 * (c1 + 2.0 * (c2 + c3) + c4)
        t = times_s[i]
        out[i, 0], out[i, 1], out[i, 2] = v, th, h
    return out, PK.STATUS_OK, 0.0
