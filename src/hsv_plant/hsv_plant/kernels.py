"""The plant's compiled kernels: every per-sample equation of the vehicle model lives here.

Plain floats, int64, numpy arrays and NamedTuples, SI units and radians (docs/model.md gives
the data and the check values). The Python layer (:mod:`hsv_plant.dynamics`,
:mod:`hsv_plant.simulator`) validates configuration, turns it into :class:`PlantParams` once
(:func:`hsv_plant.dynamics.compile_plant`) and turns the status codes returned here into
one-line errors.

Contents, by the paper's equations:

* :func:`aero_coefficients`, :func:`aero_partials`: C_L, C_D, C_M of the winged-cone fits, the
  coefficients of eq. (2) (X = q̄ S C_D, Y = q̄ S C_L, M_z = q̄ S c̄ C_M);
* the US76 table lookup (q̄ = ½ρV²) is in :mod:`hsv_plant.atmosphere_kernels`;
* :func:`state_derivative`: eq. (1), flat or spherical Earth, with the fin limit σ(δ)δ of
  eq. (9), the disturbance moment M_gz = A sin(ω_d t + phase) and an optional first-order
  actuator (lag, rate limit);
* :func:`plant_step`: fixed-step RK4 over one sample with the fin held (zero-order hold),
  ``substeps`` steps, piecewise across the arrival of a rate-limited fin;
* :func:`plant_sample`: the physical outputs at t_k (measured and true state, the applied fin,
  M_gz and ω̇(t_k⁻)) and the fit-validity box as a bitmask (:func:`validity_mask`). The lumped
  disturbance f the observer is scored against is a metric of the run, computed from these
  recorded quantities and the observer's b0 (:mod:`hsv_bringup.metrics`).

The trim and the nominal trajectory of the design schedule are design work on these kernels
(:mod:`hsv_design.kernels`).

State order (index: symbol, unit): 0 V speed_mps, 1 θ flight_path_rad, 2 ω pitch_rate_radps,
3 φ pitch_rad, 4 h altitude_m, 5 δ_a fin_actuator_rad (actuator output, lag model only).
"""
from __future__ import annotations

import math
from typing import NamedTuple

from hsv_msgs_py.kernels import njit, seconds
from hsv_plant.atmosphere_kernels import (
    altitude_in_table,
    density_and_speed_of_sound,
    density_kgpm3,
)

# Actuator models (PlantParams.actuator).
ACT_IDEAL = 0       # the fin is the limited command, held over the sample
ACT_LAG = 1         # first-order lag δ̇_a = (σ(δ_c)δ_c − δ_a)/τ, optionally rate limited
ACT_RATE = 2        # pure rate limit: ramps to the command at the limited rate, then holds

# Status bits returned by the kernels (0 = ok).
STATUS_OK = 0
STATUS_STATE_NOT_FINITE = 1     # a state variable is NaN or infinite
STATUS_FIN_NOT_FINITE = 2       # the fin input is NaN or infinite
STATUS_SPEED_NOT_POSITIVE = 4   # V <= 0
STATUS_ALTITUDE_RANGE = 8       # h outside the US76 table

# Fit-validity box bits (validity_mask).
BOX_ALPHA = 1
BOX_MACH = 2
BOX_ALTITUDE = 4


class PlantParams(NamedTuple):
    """Everything the plant kernels read, resolved once from the configuration (SI)."""

    mass_kg: float                # plant m = nominal × mass_scale
    inertia_kgm2: float           # plant J_z = nominal × inertia_scale
    inv_mass_per_kg: float
    inv_inertia_per_kgm2: float
    half_area_m2: float           # S / 2
    chord_m: float                # c̄
    fin_slope_per_rad: float      # c_e
    g_mps2: float                 # flat-Earth gravity
    earth_radius_m: float         # R_E (spherical option)
    mu_m3ps2: float               # μ (spherical option)
    spherical: bool
    fin_limit_rad: float          # σ(δ)δ limit, eq. (9)
    actuator: int                 # ACT_IDEAL, ACT_LAG, ACT_RATE
    tau_s: float                  # actuator time constant (lag model)
    rate_limit_radps: float       # actuator rate limit (inf: none)
    disturbance_amplitude_nm: float
    disturbance_frequency_radps: float
    disturbance_phase_rad: float
    sample_time_s: float          # T
    sample_time_ns: int           # T in integer ns: t_k = seconds(k T_ns), the stamp's time
    substeps: int                 # RK4 steps per sample


class PlantState(NamedTuple):
    """The plant at sample k (t_k = seconds(k T_ns), the time of its stamp)."""

    k: int
    speed_mps: float
    flight_path_rad: float
    pitch_rate_radps: float
    pitch_rad: float
    altitude_m: float
    fin_actuator_rad: float       # lag: actuator state; rate: actuator output at t_k
    fin_command_rad: float        # last command received, before the limit
    fin_held_rad: float           # limited command held over [t_k−1, t_k]
    fin_rate_radps: float         # rate model: actuator rate at t_k⁻


class PlantSample(NamedTuple):
    """Everything known at sample k (SI; measured values carry ``_measured``)."""

    k: int
    t_s: float
    pitch_measured_rad: float           # φ + noise
    pitch_rate_measured_radps: float    # ω + noise
    fin_command_rad: float              # last command received (before the limit)
    fin_applied_rad: float              # fin acting at t_k (held over the interval that ended)
    fin_rate_radps: float               # actuator δ̇ at t_k (left limit), 0 if ideal
    speed_mps: float
    flight_path_rad: float
    altitude_m: float
    pitch_rate_radps: float
    pitch_rad: float
    alpha_rad: float
    dynamic_pressure_pa: float
    mach: float
    disturbance_moment_nm: float        # M_gz(t_k)
    pitch_accel_radps2: float           # ω̇(t_k⁻) with fin_applied_rad


# ---------------------------------------------------------------------------------------------
# Aerodynamics, eq. (2)


@njit
def aero_coefficients(alpha_rad, fin_rad, omega_radps, speed_mps, chord_m, fin_slope_per_rad):
    """(C_L, C_D, C_M) of the winged-cone fits; ``fin_rad`` is the applied (limited) fin."""
    a = alpha_rad
    c_lift = 0.6203 * a
    c_drag = (0.6450 * a + 0.0043378) * a + 0.003772
    c_moment = ((-0.035 * a + 0.036617) * a + 5.3261e-6                       # static
                + chord_m / (2.0 * speed_mps) * omega_radps
                * ((-6.796 * a + 0.3015) * a - 0.2289)                        # pitch damping
                + fin_slope_per_rad * (fin_rad - a))                          # fin
    return c_lift, c_drag, c_moment


@njit
def aero_partials(alpha_rad, omega_radps, speed_mps, chord_m, fin_slope_per_rad):
    """Analytic (∂C_L/∂α, ∂C_M/∂α, ∂C_M/∂ω, ∂C_M/∂δ) of :func:`aero_coefficients`."""
    a = alpha_rad
    damping_factor = chord_m / (2.0 * speed_mps)
    dcm_dalpha = (-0.070 * a + 0.036617
                  + damping_factor * omega_radps * (-13.592 * a + 0.3015)
                  - fin_slope_per_rad)
    dcm_domega = damping_factor * ((-6.796 * a + 0.3015) * a - 0.2289)
    return 0.6203, dcm_dalpha, dcm_domega, fin_slope_per_rad


@njit
def moment_trim_fin_rad(alpha_rad, omega_radps, speed_mps, chord_m, fin_slope_per_rad):
    """Fin δ with C_M(α, ω, δ) = 0; exact, since C_M is affine in δ."""
    c_moment = aero_coefficients(alpha_rad, 0.0, omega_radps, speed_mps, chord_m,
                                 fin_slope_per_rad)[2]
    return -c_moment / fin_slope_per_rad


# ---------------------------------------------------------------------------------------------
# Equations of motion, eq. (1)


@njit
def saturate_fin(fin_rad, limit_rad):
    """σ(δ)δ of eq. (9): the fin clipped to [−limit, +limit]."""
    if fin_rad > limit_rad:
        return limit_rad
    if fin_rad < -limit_rad:
        return -limit_rad
    return fin_rad


@njit
def disturbance_moment_nm(t_s, p):
    """External pitch moment M_gz(t) = A sin(ω_d t + phase) of eq. (1)."""
    if p.disturbance_amplitude_nm == 0.0:
        return 0.0
    return p.disturbance_amplitude_nm * math.sin(p.disturbance_frequency_radps * t_s
                                                 + p.disturbance_phase_rad)


@njit
def gravity_mps2(p, altitude_m, speed_mps):
    """(g, g_net) of eq. (1): g in V̇ and g_net = g − V²/r in θ̇ (spherical Earth, g = μ/r²,
    r = R_E + h), or the constant flat-Earth g for both (the paper's form)."""
    if p.spherical:
        r = p.earth_radius_m + altitude_m
        g = p.mu_m3ps2 / (r * r)
        return g, g - speed_mps * speed_mps / r
    return p.g_mps2, p.g_mps2


class Forces(NamedTuple):
    """The fin-independent terms of eq. (1) at one point (t, V, θ, h): everything of the
    derivative that costs a table lookup or a transcendental function. :func:`plant_sample`
    computes them at (t_k, x_k) and the first RK4 stage of :func:`plant_step_from` reuses them
    (the same numbers: the sample and the step's start are the same point)."""

    rho_kgpm3: float              # ρ(h), US76
    q_s_n: float                  # q̄ S = S ½ ρ V² [N]
    sin_theta: float
    cos_theta: float
    g_mps2: float                 # g of V̇ (gravity_mps2)
    g_net_mps2: float             # g − V²/r of θ̇
    disturbance_moment_nm: float  # M_gz(t)


@njit
def state_status(speed, theta, omega, phi, h, fin_act, fin_in, p):
    """The status code of eq. (1) at this state and fin (0: the derivative is defined): not
    finite, V <= 0, h outside the atmosphere table."""
    lag = p.actuator == ACT_LAG
    if lag:
        check = speed + theta + omega + phi + h + fin_act + fin_in
    else:
        check = speed + theta + omega + phi + h + fin_in
    if not (math.isfinite(check) and speed > 0.0):     # one test for the whole state
        status = 0
        if not math.isfinite(fin_in):
            status |= STATUS_FIN_NOT_FINITE
        if not math.isfinite(speed + theta + omega + phi + h + (fin_act if lag else 0.0)):
            status |= STATUS_STATE_NOT_FINITE
        if not speed > 0.0 and math.isfinite(speed):
            status |= STATUS_SPEED_NOT_POSITIVE
        return status
    if not altitude_in_table(h):
        return STATUS_ALTITUDE_RANGE
    return STATUS_OK


@njit
def forces_at(speed, theta, h, rho_kgpm3, moment_nm, p):
    """:class:`Forces` at (V, θ, h) with ρ(h) and M_gz(t) given (the caller looks them up:
    :func:`hsv_plant.atmosphere_kernels.density_kgpm3`, :func:`disturbance_moment_nm`)."""
    q_s = p.half_area_m2 * rho_kgpm3 * speed * speed       # q̄ S, q̄ = ½ ρ V²
    g, g_net = gravity_mps2(p, h, speed)
    return Forces(rho_kgpm3, q_s, math.sin(theta), math.cos(theta), g, g_net, moment_nm)


@njit
def derivative_with(fr, speed, theta, omega, phi, fin_act, fin_in, p):
    """d/dt of (V, θ, ω, φ, h, δ_a) by eq. (1) from the :class:`Forces` ``fr`` of this point
    (the state must be valid: :func:`state_status` 0), and STATUS_OK."""
    lim = p.fin_limit_rad
    lag = p.actuator == ACT_LAG
    if lag:
        fin_cmd = saturate_fin(fin_in, lim)
        fin = saturate_fin(fin_act, lim)
    else:
        fin = fin_cmd = saturate_fin(fin_in, lim)
    q_s = fr.q_s_n
    c_lift, c_drag, c_moment = aero_coefficients(phi - theta, fin, omega, speed, p.chord_m,
                                                 p.fin_slope_per_rad)
    moment = q_s * p.chord_m * c_moment                 # M_z
    if p.disturbance_amplitude_nm != 0.0:
        moment += fr.disturbance_moment_nm              # + M_gz
    speed_dot = -q_s * c_drag * p.inv_mass_per_kg - fr.g_mps2 * fr.sin_theta
    theta_dot = (q_s * c_lift * p.inv_mass_per_kg - fr.g_net_mps2 * fr.cos_theta) / speed
    omega_dot = moment * p.inv_inertia_per_kgm2
    fin_dot = 0.0
    if lag:
        fin_dot = (fin_cmd - fin_act) / p.tau_s
        if fin_dot > p.rate_limit_radps:
            fin_dot = p.rate_limit_radps
        elif fin_dot < -p.rate_limit_radps:
            fin_dot = -p.rate_limit_radps
    return speed_dot, theta_dot, omega_dot, omega, speed * fr.sin_theta, fin_dot, STATUS_OK


@njit
def state_derivative(t_s, speed, theta, omega, phi, h, fin_act, fin_in, p):
    """d/dt of (V, θ, ω, φ, h, δ_a) by eq. (1), and a status code.

    Ideal and rate-limited actuators: ``fin_in`` is the fin (limited here), ``fin_act`` is
    ignored and its derivative is 0. Lag model: ``fin_act`` is the actuator output (limited
    here) and ``fin_in`` the command driving it. On a bad state (not finite, V <= 0, h outside
    the atmosphere) the derivative is zero and the status says why.
    """
    return _stage(speed, theta, omega, phi, h, fin_act, fin_in, disturbance_moment_nm(t_s, p),
                  p)


@njit
def _stage(v, th, w, ph, al, dl, u, moment_nm, p):
    """:func:`state_derivative` with M_gz(t) given: an RK4 stage (stages 2 and 3 share their
    time, so their M_gz)."""
    status = state_status(v, th, w, ph, al, dl, u, p)
    if status != STATUS_OK:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, status
    return derivative_with(forces_at(v, th, al, density_kgpm3(al), moment_nm, p), v, th, w, ph,
                           dl, u, p)


@njit
def _rk4(t, v, th, w, ph, al, dl, h, u0, um, u1, p, fr0, have_fr0):
    """One classical RK4 step of length h; fin input u0, um, u1 at t, t + h/2, t + h. With
    ``have_fr0`` the first stage takes the :class:`Forces` ``fr0`` of its point (t, x)."""
    if have_fr0:
        s1 = state_status(v, th, w, ph, al, dl, u0, p)
        if s1 != STATUS_OK:
            a1 = b1 = c1 = d1 = e1 = g1 = 0.0
        else:
            a1, b1, c1, d1, e1, g1, s1 = derivative_with(fr0, v, th, w, ph, dl, u0, p)
    else:
        a1, b1, c1, d1, e1, g1, s1 = _stage(v, th, w, ph, al, dl, u0,
                                            disturbance_moment_nm(t, p), p)
    hh = 0.5 * h
    m_half = disturbance_moment_nm(t + hh, p)
    a2, b2, c2, d2, e2, g2, s2 = _stage(
        v + hh * a1, th + hh * b1, w + hh * c1, ph + hh * d1, al + hh * e1,
        dl + hh * g1, um, m_half, p)
    a3, b3, c3, d3, e3, g3, s3 = _stage(
        v + hh * a2, th + hh * b2, w + hh * c2, ph + hh * d2, al + hh * e2,
        dl + hh * g2, um, m_half, p)
    a4, b4, c4, d4, e4, g4, s4 = _stage(
        v + h * a3, th + h * b3, w + h * c3, ph + h * d3, al + h * e3, dl + h * g3,
        u1, disturbance_moment_nm(t + h, p), p)
    h6 = h / 6.0
    return (v + h6 * (a1 + 2.0 * (a2 + a3) + a4), th + h6 * (b1 + 2.0 * (b2 + b3) + b4),
            w + h6 * (c1 + 2.0 * (c2 + c3) + c4), ph + h6 * (d1 + 2.0 * (d2 + d3) + d4),
            al + h6 * (e1 + 2.0 * (e2 + e3) + e4), dl + h6 * (g1 + 2.0 * (g2 + g3) + g4),
            s1 | s2 | s3 | s4)


@njit
def plant_step(p, s, fin_cmd_rad):
    """Advance from t_k to t_k+1 with ``fin_cmd_rad`` held (limited by eq. 9); returns
    (state at k+1, status). On a non-zero status the returned state is ``s`` unchanged."""
    return plant_step_from(p, s, fin_cmd_rad, _NO_FORCES, False)


@njit
def plant_step_from(p, s, fin_cmd_rad, fr0, have_fr0):
    """:func:`plant_step` with the :class:`Forces` of its start (t_k, x_k) given when
    ``have_fr0`` (those :func:`plant_sample_forces` returned for ``s``): the same numbers,
    four table lookups and transcendentals fewer."""
    if not math.isfinite(fin_cmd_rad):
        return s, STATUS_FIN_NOT_FINITE
    u = saturate_fin(fin_cmd_rad, p.fin_limit_rad)
    T = p.sample_time_s
    t0 = seconds(s.k * p.sample_time_ns)
    v, th, w, ph, al, dl = (s.speed_mps, s.flight_path_rad, s.pitch_rate_radps, s.pitch_rad,
                            s.altitude_m, s.fin_actuator_rad)
    status = 0
    fin_act = dl
    fin_rate = 0.0
    first = have_fr0             # the first RK4 step starts at (t_k, x_k): its forces are fr0
    if p.actuator == ACT_RATE:
        # The fin ramps from δ_k to u at the rate limit, then holds; RK4 is split at the
        # arrival time so that each piece has a smooth input.
        rate = p.rate_limit_radps
        start = s.fin_actuator_rad
        delta = u - start
        t_arrive = abs(delta) / rate
        slope = math.copysign(rate, delta)
        n = p.substeps
        for piece in range(2):
            if piece == 0:
                if not t_arrive > 0.0:
                    continue
                a, b, c0, sl = 0.0, min(t_arrive, T), start, slope
            else:
                if not t_arrive < T:
                    continue
                a, b, c0, sl = t_arrive, T, u, 0.0
            m = max(1, math.ceil(n * (b - a) / T - 1e-9))
            h = (b - a) / m
            for i in range(m):
                ta = a + i * h
                if sl != 0.0:
                    v, th, w, ph, al, dl, st = _rk4(t0 + ta, v, th, w, ph, al, dl, h,
                                                    c0 + sl * ta, c0 + sl * (ta + 0.5 * h),
                                                    c0 + sl * (ta + h), p, fr0, first)
                else:
                    v, th, w, ph, al, dl, st = _rk4(t0 + ta, v, th, w, ph, al, dl, h, c0, c0,
                                                    c0, p, fr0, first)
                first = False
                status |= st
        if t_arrive >= T:
            fin_act = start + slope * T
            fin_rate = slope if delta != 0.0 else 0.0
        else:
            fin_act = u
            fin_rate = 0.0
        dl = fin_act
    else:
        h = T / p.substeps
        for i in range(p.substeps):
            v, th, w, ph, al, dl, st = _rk4(t0 + i * h, v, th, w, ph, al, dl, h, u, u, u, p,
                                            fr0, first)
            first = False
            status |= st
        fin_act = dl
    if status != 0:
        return s, status
    return PlantState(s.k + 1, v, th, w, ph, al, fin_act, fin_cmd_rad, u, fin_rate), STATUS_OK


_NO_FORCES = Forces(math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)


@njit
def validity_mask(alpha_rad, mach, altitude_m, box):
    """Bits (BOX_ALPHA, BOX_MACH, BOX_ALTITUDE) of the fit box ``box`` = (α_lo, α_hi, M_lo,
    M_hi, h_lo, h_hi) that the condition is outside of (NaN counts as outside)."""
    mask = 0
    if not box[0] <= alpha_rad <= box[1]:
        mask |= BOX_ALPHA
    if not box[2] <= mach <= box[3]:
        mask |= BOX_MACH
    if not box[4] <= altitude_m <= box[5]:
        mask |= BOX_ALTITUDE
    return mask


@njit(inline='always')
def plant_sample(p, s, noise_pitch_rad, noise_rate_radps):
    """The sample at t_k = seconds(k T_ns), the time of its stamp (outputs of the plant node),
    and a status code.

    The fin applied at t_k is the one that acted over [t_k−1, t_k]; ω̇ is its left limit.
    """
    out, status, _fr = plant_sample_forces(p, s, noise_pitch_rad, noise_rate_radps)
    return out, status


@njit(inline='always')
def plant_sample_forces(p, s, noise_pitch_rad, noise_rate_radps):
    """:func:`plant_sample` and the :class:`Forces` of (t_k, x_k), for
    :func:`plant_step_from` (NaN forces when the status is not 0)."""
    t = seconds(s.k * p.sample_time_ns)
    v, th, w, ph, h = (s.speed_mps, s.flight_path_rad, s.pitch_rate_radps, s.pitch_rad,
                       s.altitude_m)
    if p.actuator == ACT_RATE:
        fin_applied = s.fin_actuator_rad
        fin_act, fin_in = 0.0, fin_applied
    elif p.actuator == ACT_LAG:
        fin_applied = saturate_fin(s.fin_actuator_rad, p.fin_limit_rad)
        fin_act, fin_in = s.fin_actuator_rad, s.fin_held_rad
    else:
        fin_applied = s.fin_held_rad
        fin_act, fin_in = 0.0, fin_applied
    status = state_status(v, th, w, ph, h, fin_act, fin_in, p)
    if status != 0:
        nan = math.nan
        fin_rate = s.fin_rate_radps if p.actuator == ACT_RATE else 0.0
        return PlantSample(s.k, t, nan, nan, s.fin_command_rad, fin_applied, fin_rate, v, th, h,
                           w, ph, ph - th, nan, nan, nan, nan), status, _NO_FORCES
    rho, sound = density_and_speed_of_sound(h)
    fr = forces_at(v, th, h, rho, disturbance_moment_nm(t, p), p)
    d = derivative_with(fr, v, th, w, ph, fin_act, fin_in, p)
    if p.actuator == ACT_RATE:
        fin_rate = s.fin_rate_radps
    elif p.actuator == ACT_LAG:
        fin_rate = d[5]
    else:
        fin_rate = 0.0
    qbar = 0.5 * rho * v * v
    return PlantSample(s.k, t, ph + noise_pitch_rad, w + noise_rate_radps, s.fin_command_rad,
                       fin_applied, fin_rate, v, th, h, w, ph, ph - th, qbar, v / sound,
                       fr.disturbance_moment_nm, d[2]), STATUS_OK, fr
