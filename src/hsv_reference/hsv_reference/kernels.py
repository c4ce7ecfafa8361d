"""The reference's compiled kernel: φ_r(t), φ̇_r(t), φ̈_r(t) of every profile (ROS-free).

A profile depends on time only; :class:`ReferenceParams` holds all three kinds' data (the
unused arrays empty) and :func:`reference_sample` evaluates the one ``kind`` names. The shapes
are defined in docs/model.md ("The pitch reference") and in :mod:`hsv_reference.profiles`,
which builds the parameters:

* REF_REENTRY: φ0 + Σ amp_i S(t; t0_i, T_r) + [t ≥ t_s] A sin(ω (t − t_s)) (optionally faded
  in by S(t; t_s, T_r)), with the cosine blend S of :func:`cosine_blend`;
* REF_WAYPOINTS: hold-and-blend, the move to pitch_i starts at t_i and takes T_r;
* REF_CSV: a cubic spline table (coefficients from scipy's not-a-knot CubicSpline), the first
  and last pitch held outside it.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hsv_msgs_py.kernels import njit

REF_REENTRY = 0
REF_WAYPOINTS = 1
REF_CSV = 2


class ReferenceParams(NamedTuple):
    """Data of one profile (SI, rad); arrays of the other kinds are empty."""

    kind: int
    phi0_rad: float
    transition_s: float            # T_r of every cosine blend
    step_t0_s: np.ndarray          # reentry: blend starts, sorted
    step_amp_rad: np.ndarray       # reentry: blend amplitudes
    sine_start_s: float            # reentry: start of the sine segment
    sine_amp_rad: float
    sine_rate_radps: float         # 2π / period
    sine_ramp: bool                # reentry: fade the sine in over T_r
    wp_times_s: np.ndarray         # waypoints: t_i, strictly increasing
    wp_pitch_rad: np.ndarray       # waypoints: pitch_i
    knots_s: np.ndarray            # csv: spline knots
    coeffs: np.ndarray             # csv: (n_knots − 1, 4) cubic coefficients a, b, c, d
    first_rad: float               # csv: pitch held before the first knot
    last_rad: float                # csv: pitch held after the last knot


@njit
def cosine_blend(x_s, transition_s):
    """S, dS/dt [1/s], d²S/dt² [1/s²] of S(x) = ½ − ½ cos(π x/T) on 0 < x < T, 0 before,
    1 after (x = t − t0)."""
    if x_s <= 0.0:
        return 0.0, 0.0, 0.0
    if x_s >= transition_s:
        return 1.0, 0.0, 0.0
    rate = math.pi / transition_s
    arg = rate * x_s
    return 0.5 - 0.5 * math.cos(arg), 0.5 * rate * math.sin(arg), 0.5 * rate * rate * math.cos(arg)


@njit(inline='always')
def _reentry(rp, t_s):
    phi = rp.phi0_rad
    phi_dot = 0.0
    phi_ddot = 0.0
    big_t = rp.transition_s
    for i in range(rp.step_t0_s.shape[0]):
        x = t_s - rp.step_t0_s[i]
        if x <= 0.0:
            break  # blends are sorted by start time
        amp = rp.step_amp_rad[i]
        if x >= big_t:
            phi += amp  # blend complete (S = 1, S' = S'' = 0)
            continue
        s, ds, dds = cosine_blend(x, big_t)
        phi += amp * s
        phi_dot += amp * ds
        phi_ddot += amp * dds
    if t_s >= rp.sine_start_s:
        x = t_s - rp.sine_start_s
        amp = rp.sine_amp_rad
        rate = rp.sine_rate_radps
        sn = math.sin(rate * x)
        cs = math.cos(rate * x)
        psi, dpsi, ddpsi = amp * sn, amp * rate * cs, -amp * rate * rate * sn
        if rp.sine_ramp:
            w, dw, ddw = cosine_blend(x, big_t)
            psi, dpsi, ddpsi = (w * psi, dw * psi + w * dpsi,
                                ddw * psi + 2.0 * dw * dpsi + w * ddpsi)
        phi += psi
        phi_dot += dpsi
        phi_ddot += ddpsi
    return phi, phi_dot, phi_ddot


@njit(inline='always')
def _waypoints(rp, t_s):
    j = np.searchsorted(rp.wp_times_s, t_s, side='right')   # waypoints with t_i <= t
    if j <= 1:
        return rp.wp_pitch_rad[0], 0.0, 0.0
    i = j - 1  # the last move that has started: pitch_{i-1} -> pitch_i from t_i
    base = rp.wp_pitch_rad[i - 1]
    step = rp.wp_pitch_rad[i] - base
    s, ds, dds = cosine_blend(t_s - rp.wp_times_s[i], rp.transition_s)
    return base + step * s, step * ds, step * dds


@njit(inline='always')
def _spline(rp, t_s):
    knots = rp.knots_s
    n = knots.shape[0]
    if t_s <= knots[0]:
        return rp.first_rad, 0.0, 0.0
    if t_s >= knots[n - 1]:
        return rp.last_rad, 0.0, 0.0
    i = np.searchsorted(knots, t_s, side='right') - 1
    a, b, c, d = rp.coeffs[i, 0], rp.coeffs[i, 1], rp.coeffs[i, 2], rp.coeffs[i, 3]
    dt = t_s - knots[i]
    return (((a * dt + b) * dt + c) * dt + d, (3.0 * a * dt + 2.0 * b) * dt + c,
            6.0 * a * dt + 2.0 * b)


@njit(inline='always')
def reference_sample(rp, t_s):
    """(φ_r [rad], φ̇_r [rad/s], φ̈_r [rad/s²]) at t_s [s]."""
    if rp.kind == REF_REENTRY:
        return _reentry(rp, t_s)
    if rp.kind == REF_WAYPOINTS:
        return _waypoints(rp, t_s)
    return _spline(rp, t_s)
