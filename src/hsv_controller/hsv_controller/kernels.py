"""The control laws' compiled kernels: adaptive backstepping (eqs. 21-26) and ADRC (eq. 36).

Symbols are the paper's (docs/control.md explains the two decisions the text forces and the
projection box; :mod:`hsv_controller.backstepping` and :mod:`hsv_controller.adrc` are the
Python face with the validated configurations):

* e1 = φ_r − x1 (21), χ1 = c1 e1 + φ̇_r (21), e2 = χ1 − x2 (22), χ̇1 = −c1² e1 + c1 e2 + φ̈_r (24);
* (25) δz = (c/a4) γ̂ (χ̇1 − f̂ + η̂) e2 + (c2/a4) e2 ('printed'), or with |χ̇1 − f̂| ('proof');
* (26) η̂̇ = λ1 c e2², γ̂̇ = λ2 c e2² γ̂³ (ϑ + η̂), ϑ = |χ̇1 − f̂|, integrated exactly over a
  sample with e2 and ϑ held, or by forward Euler; projection clips to the box;
* (36) δz = (kp e + kd ė − f̂)/b0 ('standard') or kp e + kd ė − f̂ ('printed'), kp and kd
  interpolated in time in the gain table;
* sliding mode (docs/control.md): s = ė + λ e, δz = (φ̈_r + λ ė − f̂ + k sat(s/Φ))/b0.

Each law's ``*_step`` is its kernel of the law interface (:mod:`hsv_controller.law`: float64
parameter, state and internals arrays, one signature); the equations stay in the small kernels
above it, which the offline tools and tests call directly.

x1, x2 are the measured pitch and rate or the ESO's x̂1, x̂2 (the caller picks); f̂ = x̂3 and
b0 = a4 come from the ESO.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hsv_controller.law import law_kernel
from hsv_msgs_py.kernels import interp_clamped, njit

LAW_PRINTED = 0        # eq. (25) as printed: γ̂ (χ̇1 − f̂ + η̂)
LAW_PROOF = 1          # the proof's (28)-(30) variant: γ̂ (|χ̇1 − f̂| + η̂)
UPDATE_EXACT = 0       # closed-form solution of (26) over a sample
UPDATE_EULER = 1       # forward Euler of (26)
ADRC_STANDARD = 0      # (kp e + kd ė − f̂) / b0
ADRC_PRINTED = 1       # kp e + kd ė − f̂, eq. (36) as printed


class BacksteppingParams(NamedTuple):
    c1: float                 # [1/s]
    c2: float                 # [1/s]
    c: float                  # [s/rad]
    lambda1: float
    lambda2: float
    law: int                  # LAW_PRINTED, LAW_PROOF
    projection: bool
    gamma_hat_min: float
    gamma_hat_max: float
    eta_hat_max: float        # [rad/s²]
    integrator: int           # UPDATE_EXACT, UPDATE_EULER
    sample_time_s: float


class BacksteppingState(NamedTuple):
    """Adaptive estimates: eta_hat [rad/s²] (bound of |f̂ − f|) and gamma_hat [-] (≈ 1/γ)."""

    eta_hat: float
    gamma_hat: float


class BacksteppingOutput(NamedTuple):
    """One evaluation of eqs. (21)-(25). ``fin_cmd_rad`` is the unsaturated δz."""

    fin_cmd_rad: float       # δz, eq. (25), before the ±limit
    e1_rad: float            # φr − x1, eq. (21)
    e2_radps: float          # χ1 − x2, eq. (22)
    chi1_radps: float        # virtual control χ1, eq. (21)
    chi1_dot_radps2: float   # χ̇1, eq. (24)
    vartheta_radps2: float   # ϑ = |χ̇1 − f̂|, used by the update law (26)
    adaptive_rad: float      # (c/a4) γ̂ (· + η̂) e2 part of δz
    linear_rad: float        # (c2/a4) e2 part of δz


class AdrcParams(NamedTuple):
    form: int                 # ADRC_STANDARD, ADRC_PRINTED
    times_s: np.ndarray       # gain table feature times
    kp: np.ndarray            # [1/s²] (standard form)
    kd: np.ndarray            # [1/s]  (standard form)


class AdrcOutput(NamedTuple):
    """One evaluation of eq. (36). ``fin_cmd_rad`` is the unsaturated δz."""

    fin_cmd_rad: float       # δz before the ±limit
    e_rad: float             # φr − x1
    e_dot_radps: float       # φ̇r − x2
    kp_ps2: float            # scheduled kp at t [1/s²]
    kd_ps: float             # scheduled kd at t [1/s]


@njit(inline='always')   # into its law step (a call there costs as much as the math)
def backstepping_command(p, s, phi_r, phi_r_dot, phi_r_ddot, x1, x2, f_hat, b0):
    """δz of eq. (25) (or its 'proof' variant) with the errors of (21)-(24).

    Angles rad, rates rad/s, φ̈_r and f̂ rad/s², b0 = a4 [1/s²]. Positive e1 (reference above
    pitch) gives a positive (nose-up) command.
    """
    c1 = p.c1
    e1 = phi_r - x1                                   # (21)
    chi1 = c1 * e1 + phi_r_dot                        # (21)
    e2 = chi1 - x2                                    # (22)
    chi1_dot = -c1 * c1 * e1 + c1 * e2 + phi_r_ddot   # (24)
    d = chi1_dot - f_hat
    vartheta = abs(d)
    factor = d if p.law == LAW_PRINTED else vartheta
    adaptive = p.c / b0 * s.gamma_hat * (factor + s.eta_hat) * e2   # (25)
    linear = p.c2 / b0 * e2                                         # (25)
    return BacksteppingOutput(adaptive + linear, e1, e2, chi1, chi1_dot, vartheta, adaptive,
                              linear)


@njit(inline='always')
def backstepping_update(p, s, out):
    """η̂, γ̂ of eq. (26) advanced over one sample with e2 and ϑ of ``out`` held.

    Exact: η̂ grows linearly; γ̂⁻² decreases by 2 λ2 c e2² ∫(ϑ + η̂) dτ, so γ̂⁺ = γ̂ /
    sqrt(1 − 2 γ̂² K) (inf if the exact solution escapes inside the sample). Projection clips
    to the box, the exact projection here since both estimates never decrease; the η̂ integral
    accounts for η̂ reaching its bound inside the sample.
    """
    t = p.sample_time_s
    ce22 = p.c * out.e2_radps * out.e2_radps
    eta0 = s.eta_hat
    gamma0 = s.gamma_hat
    eta_rate = p.lambda1 * ce22                      # η̂̇ = λ1 c e2²  (26)
    eta1 = eta0 + eta_rate * t
    if p.integrator == UPDATE_EULER:
        gamma1 = gamma0 + t * p.lambda2 * ce22 * gamma0 * gamma0 * gamma0 * (
            out.vartheta_radps2 + eta0)
        if p.projection:
            eta1 = min(eta1, p.eta_hat_max)
            gamma1 = min(max(gamma1, p.gamma_hat_min), p.gamma_hat_max)
        return BacksteppingState(eta1, gamma1)
    if p.projection and eta1 > p.eta_hat_max:
        eta_max = p.eta_hat_max
        t_hit = (eta_max - eta0) / eta_rate if eta0 < eta_max else 0.0
        eta_int = eta0 * t_hit + 0.5 * eta_rate * t_hit * t_hit + eta_max * (t - t_hit)
        eta1 = eta_max
    else:
        eta_int = eta0 * t + 0.5 * eta_rate * t * t
    big_k = p.lambda2 * ce22 * (out.vartheta_radps2 * t + eta_int)
    denom = 1.0 - 2.0 * gamma0 * gamma0 * big_k      # γ̂⁻²(t+T) γ̂²(t)
    gamma1 = gamma0 / math.sqrt(denom) if denom > 0.0 else math.inf
    if p.projection:
        gamma1 = min(max(gamma1, p.gamma_hat_min), p.gamma_hat_max)
    return BacksteppingState(eta1, gamma1)


@njit(inline='always')
def adrc_gains(p, t_s):
    """(kp, kd) at time t_s: linear between the table's feature times, constant outside."""
    return interp_clamped(t_s, p.times_s, p.kp), interp_clamped(t_s, p.times_s, p.kd)


@njit(inline='always')
def adrc_law(form, kp, kd, e, e_dot, f_hat, b0):
    """δz of eq. (36): standard (kp e + kd ė − f̂)/b0, or kp e + kd ė − f̂ as printed."""
    if form == ADRC_STANDARD:
        return (kp * e + kd * e_dot - f_hat) / b0
    return kp * e + kd * e_dot - f_hat


@njit(inline='always')
def adrc_command(p, t_s, phi_r, phi_r_dot, x1, x2, f_hat, b0):
    """Scheduled ADRC command of eq. (36) at time t_s."""
    kp, kd = adrc_gains(p, t_s)
    e = phi_r - x1
    e_dot = phi_r_dot - x2
    return AdrcOutput(adrc_law(p.form, kp, kd, e, e_dot, f_hat, b0), e, e_dot, kp, kd)


@njit(inline='always')
def hand_overs_done(switch_steps, k):
    """How many hand-overs have taken effect by sample k (``switch_steps`` increasing): the
    law flying at k is the first one when this is even. The node and the compiled loop both."""
    n = 0
    for j in range(switch_steps.shape[0]):
        if switch_steps[j] <= k:
            n += 1
    return n


@njit(inline='always')
def feedback_states(estimated, u):
    """(x1, x2) of a law: the ESO's x̂1, x̂2 (``estimated`` non-zero) or the measured φ, ω."""
    if estimated != 0.0:
        return u.x1_hat_rad, u.x2_hat_radps
    return u.pitch_rad, u.rate_radps


# -- the laws' kernels of the law interface (parameter layouts: the packers beside the configs)
# backstepping: hsv_controller.backstepping.pack_backstepping
BS_C1, BS_C2, BS_C, BS_LAMBDA1, BS_LAMBDA2, BS_LAW, BS_PROJECTION = 0, 1, 2, 3, 4, 5, 6
BS_GAMMA_MIN, BS_GAMMA_MAX, BS_ETA_MAX, BS_INTEGRATOR, BS_ESTIMATED = 7, 8, 9, 10, 11
BS_ETA_HAT, BS_GAMMA_HAT = 0, 1          # state


@law_kernel
def backstepping_step(p, s, u, out):
    """Eqs. (21)-(26) for one sample: δz of (25), then η̂, γ̂ advanced by (26) in ``s``.
    Internals (``BACKSTEPPING_FIELDS``): the errors, χ1, χ̇1, the estimates *before* this
    sample's update, the two parts of δz, b0 and δz."""
    bp = BacksteppingParams(p[BS_C1], p[BS_C2], p[BS_C], p[BS_LAMBDA1], p[BS_LAMBDA2],
                            int(p[BS_LAW]), p[BS_PROJECTION] != 0.0, p[BS_GAMMA_MIN],
                            p[BS_GAMMA_MAX], p[BS_ETA_MAX], int(p[BS_INTEGRATOR]),
                            u.sample_time_s)
    x1, x2 = feedback_states(p[BS_ESTIMATED], u)
    st = BacksteppingState(s[BS_ETA_HAT], s[BS_GAMMA_HAT])
    o = backstepping_command(bp, st, u.phi_r_rad, u.phi_r_dot_radps, u.phi_r_ddot_radps2, x1,
                             x2, u.f_hat_radps2, u.b0_radps2)
    out[0], out[1], out[2], out[3] = o.e1_rad, o.e2_radps, o.chi1_radps, o.chi1_dot_radps2
    out[4], out[5], out[6], out[7] = st.eta_hat, st.gamma_hat, o.adaptive_rad, o.linear_rad
    out[8], out[9] = u.b0_radps2, o.fin_cmd_rad
    new = backstepping_update(bp, st, o)
    s[BS_ETA_HAT], s[BS_GAMMA_HAT] = new.eta_hat, new.gamma_hat
    return o.fin_cmd_rad


# adrc: hsv_controller.adrc.pack_adrc: [form, estimated, n, times_s (n), kp (n), kd (n)]
ADRC_FORM, ADRC_ESTIMATED, ADRC_N, ADRC_TABLE = 0, 1, 2, 3


@law_kernel
def adrc_step(p, s, u, out):
    """Eq. (36) with the gains scheduled at t_k. Internals (``ADRC_FIELDS``): e, ė, kp, kd,
    b0 and δz."""
    n = int(p[ADRC_N])
    a = ADRC_TABLE
    params = AdrcParams(int(p[ADRC_FORM]), p[a:a + n], p[a + n:a + 2 * n],
                        p[a + 2 * n:a + 3 * n])
    x1, x2 = feedback_states(p[ADRC_ESTIMATED], u)
    o = adrc_command(params, u.t_s, u.phi_r_rad, u.phi_r_dot_radps, x1, x2, u.f_hat_radps2,
                     u.b0_radps2)
    out[0], out[1], out[2], out[3] = o.e_rad, o.e_dot_radps, o.kp_ps2, o.kd_ps
    out[4], out[5] = u.b0_radps2, o.fin_cmd_rad
    return o.fin_cmd_rad


@njit(inline='always')
def sat(x):
    """The boundary layer's saturation: x inside [−1, 1], sign(x) outside."""
    return min(1.0, max(-1.0, x))


@njit(inline='always')
def sliding_mode_command(lam, k, phi, e, e_dot, phi_r_ddot, f_hat, b0):
    """δz = (φ̈_r + λ ė − f̂ + k sat(s/Φ)) / b0 with s = ė + λ e (docs/control.md).

    With f̂ ≈ f and b0 = a4, ë = φ̈_r − (f + b0 δ) ≈ −λ ė − k sat(s/Φ): ṡ = −k sat(s/Φ), so s
    reaches the layer |s| ≤ Φ in finite time and decays exponentially with rate k/Φ inside it;
    on s = 0 the error decays as e^{−λ t}. Returns (δz, s)."""
    s = e_dot + lam * e
    return (phi_r_ddot + lam * e_dot - f_hat + k * sat(s / phi)) / b0, s


# sliding_mode: pack_fields of SlidingModeConfig: [lambda_ps, k_radps2, phi_radps, feedback]
SM_LAMBDA, SM_K, SM_PHI, SM_ESTIMATED = 0, 1, 2, 3


@law_kernel
def sliding_mode_step(p, s, u, out):
    """The sliding-mode law for one sample. Internals (``SLIDING_MODE_FIELDS``): e, ė, s,
    sat(s/Φ), b0 and δz."""
    x1, x2 = feedback_states(p[SM_ESTIMATED], u)
    e = u.phi_r_rad - x1
    e_dot = u.phi_r_dot_radps - x2
    fin, surface = sliding_mode_command(p[SM_LAMBDA], p[SM_K], p[SM_PHI], e, e_dot,
                                        u.phi_r_ddot_radps2, u.f_hat_radps2, u.b0_radps2)
    out[0], out[1], out[2], out[3] = e, e_dot, surface, sat(surface / p[SM_PHI])
    out[4], out[5] = u.b0_radps2, fin
    return fin
