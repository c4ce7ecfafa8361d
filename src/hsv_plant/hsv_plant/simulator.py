"""The one stepping core of the plant: the ROS plant node and the offline runner both call it.

Discrete-time contract (lock-step, zero-order hold)::

    sim = PlantSimulator(PlantConfig(), 0.01, InitialCondition())
    s0 = sim.sample()            # sample at t_0 (measured pitch and rate, true state)
    sim.step(fin_cmd_rad)        # fin held over [t_0, t_1), fixed-step RK4 (``substeps``)
    s1 = sim.sample()            # sample at t_1 ...

Equations: :mod:`hsv_plant.dynamics` (paper eq. 1 with the fits of eq. 2; the command limited by
σ(δ)δ of eq. 9). The fin before the first command is the trim fin. ``sample()`` also gives the
true lumped disturbance of eqs. (7)-(8) as the ESO (eq. 15) with input gain b0 sees it:
f = ω̇ − b0 · δ_applied, where ω̇ is the left limit at t_k (the fin of the interval that ended).

Actuator: ideal (default); first-order lag with optional rate limit (``actuator_time_constant_s``
> 0, the actuator output is a 6th state); or a pure rate limit (time constant 0, rate limit > 0:
the fin ramps towards the command at the limited rate and then holds, integrated piecewise
across the instant it arrives).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, NamedTuple, Sequence

import numpy as np

from hsv_msgs_py.config import param, validate

from hsv_plant.atmosphere import ALTITUDE_RANGE_M, density_and_speed_of_sound, speed_of_sound_mps
from hsv_plant.dynamics import (PlantConfig, PlantParameters, dynamic_pressure_pa,
                                disturbance_moment_nm, saturate_fin, state_derivative)
from hsv_plant.linearize import fin_effectiveness_radps2
from hsv_plant.trim import TrimPoint, moment_trim_fin_rad, trim
from hsv_plant.vehicle import (FIT_ALPHA_RANGE_RAD, FIT_ALTITUDE_RANGE_M, FIT_MACH_RANGE,
                               WingedCone, validity_violations)

__all__ = ['InitialCondition', 'PlantSample', 'PlantSimulator', 'B0Function']

B0Function = Callable[[float, float, float], float]     # b0(t_s, speed_mps, altitude_m)
_NOISE_BLOCK = 1024               # normals drawn per refill (pitch, rate alternate)
_RK4_MAX_STEP_OVER_TAU = 2.5      # RK4 is stable for h/τ < 2.78 on the actuator lag
_IDEAL, _LAG, _RATE = 'ideal', 'lag', 'rate'


@dataclasses.dataclass(frozen=True)
class InitialCondition:
    """Initial flight condition (ω = 0). With ``trim`` α and δ come from :func:`trim`."""

    altitude_m: float = param(33528.0, unit='m', doc='initial geometric altitude',
                              lo=ALTITUDE_RANGE_M[0], hi=ALTITUDE_RANGE_M[1])
    speed_mps: float = param(4590.0, unit='m/s', doc='initial speed', lo=0.0, lo_open=True)
    flight_path_deg: float = param(0.0, unit='deg', doc='initial flight-path angle theta',
                                   lo=-90.0, hi=90.0)
    trim: bool = param(True, doc='start trimmed (alpha and fin from trim(), pitch = theta + '
                                 'alpha) for the plant mass and inertia')
    alpha_deg: float = param(0.0, unit='deg', doc='initial angle of attack when trim is false',
                             lo=-90.0, hi=90.0)
    fin_deg: float = param(0.0, unit='deg', doc='initial fin when trim is false',
                           lo=-90.0, hi=90.0)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def flight_path_rad(self) -> float:
        return math.radians(self.flight_path_deg)

    @property
    def alpha_rad(self) -> float:
        return math.radians(self.alpha_deg)

    @property
    def fin_rad(self) -> float:
        return math.radians(self.fin_deg)


class PlantSample(NamedTuple):
    """Everything known at sample k (SI units; measured values carry ``_measured``)."""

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
    b0_radps2: float                    # b0(t_k, V, h) used for the lumped disturbance
    lumped_disturbance_radps2: float    # f = ω̇ − b0 fin_applied (eqs. 7-8 as the ESO sees it)


def _rk4_5(t, x, h, u0, um, u1, p):
    """One classical RK4 step of the 5-state model with fin u0, um, u1 at t, t+h/2, t+h."""
    f = state_derivative
    v, th, w, ph, al = x
    a1, b1, c1, d1, e1 = f(t, x, u0, p)
    hh = 0.5 * h
    a2, b2, c2, d2, e2 = f(t + hh, (v + hh * a1, th + hh * b1, w + hh * c1, ph + hh * d1,
                                    al + hh * e1), um, p)
    a3, b3, c3, d3, e3 = f(t + hh, (v + hh * a2, th + hh * b2, w + hh * c2, ph + hh * d2,
                                    al + hh * e2), um, p)
    a4, b4, c4, d4, e4 = f(t + h, (v + h * a3, th + h * b3, w + h * c3, ph + h * d3,
                                   al + h * e3), u1, p)
    h6 = h / 6.0
    return (v + h6 * (a1 + 2.0 * (a2 + a3) + a4), th + h6 * (b1 + 2.0 * (b2 + b3) + b4),
            w + h6 * (c1 + 2.0 * (c2 + c3) + c4), ph + h6 * (d1 + 2.0 * (d2 + d3) + d4),
            al + h6 * (e1 + 2.0 * (e2 + e3) + e4))


def _rk4_6(t, x, h, u, p):
    """One classical RK4 step of the 6-state model (actuator lag) with command u."""
    f = state_derivative
    v, th, w, ph, al, dl = x
    a1, b1, c1, d1, e1, g1 = f(t, x, u, p)
    hh = 0.5 * h
    a2, b2, c2, d2, e2, g2 = f(t + hh, (v + hh * a1, th + hh * b1, w + hh * c1, ph + hh * d1,
                                        al + hh * e1, dl + hh * g1), u, p)
    a3, b3, c3, d3, e3, g3 = f(t + hh, (v + hh * a2, th + hh * b2, w + hh * c2, ph + hh * d2,
                                        al + hh * e2, dl + hh * g2), u, p)
    a4, b4, c4, d4, e4, g4 = f(t + h, (v + h * a3, th + h * b3, w + h * c3, ph + h * d3,
                                       al + h * e3, dl + h * g3), u, p)
    h6 = h / 6.0
    return (v + h6 * (a1 + 2.0 * (a2 + a3) + a4), th + h6 * (b1 + 2.0 * (b2 + b3) + b4),
            w + h6 * (c1 + 2.0 * (c2 + c3) + c4), ph + h6 * (d1 + 2.0 * (d2 + d3) + d4),
            al + h6 * (e1 + 2.0 * (e2 + e3) + e4), dl + h6 * (g1 + 2.0 * (g2 + g3) + g4))


class PlantSimulator:
    """Fixed-step RK4 plant with ZOH fin, noise, actuator options and the true disturbance.

    ``initial`` is an :class:`InitialCondition` or a raw state (V, θ, ω, φ, h); for a raw state
    ``initial_fin_rad`` gives the fin before the first command (default: the fin with C_M = 0
    at the state's α and ω). ``b0_fn(t_s, speed_mps, altitude_m)`` is the observer's input gain,
    used only for the true lumped disturbance (default: the live nominal a4 = q̄ S c̄ c_e / J_z).
    """

    def __init__(self, config: PlantConfig, sample_time_s: float,
                 initial: InitialCondition | Sequence[float] = InitialCondition(),
                 vehicle: WingedCone = WingedCone(), b0_fn: B0Function | None = None,
                 initial_fin_rad: float | None = None) -> None:
        if not isinstance(config, PlantConfig):
            raise TypeError(f'config must be a PlantConfig, not {type(config).__name__}')
        if isinstance(sample_time_s, bool) or not isinstance(sample_time_s, (int, float)) \
                or not (math.isfinite(sample_time_s) and sample_time_s > 0.0):
            raise ValueError(f'sample_time_s = {sample_time_s!r} must be a positive number')
        self.config = config
        self.vehicle = vehicle
        self.sample_time_s = float(sample_time_s)
        self.params = p = PlantParameters.from_config(config, vehicle)
        self._substeps = config.substeps
        self._h = self.sample_time_s / config.substeps
        self._limit = p.fin_limit_rad
        self.trim_point: TrimPoint | None = None

        state, fin0 = self._initial_state(initial, initial_fin_rad)
        if abs(fin0) > self._limit:
            raise ValueError(f'initial fin {math.degrees(fin0):.4g} deg exceeds the fin limit '
                             f'{config.fin_limit_deg:g} deg')
        if config.actuator_time_constant_s > 0.0:
            self._mode = _LAG
            ratio = self._h / config.actuator_time_constant_s
            if ratio > _RK4_MAX_STEP_OVER_TAU:
                raise ValueError(
                    f'plant.actuator_time_constant_s = {config.actuator_time_constant_s!r} s is '
                    f'too short for the RK4 step {self._h:g} s (needs step/tau <= '
                    f'{_RK4_MAX_STEP_OVER_TAU}); raise plant.substeps')
            state = tuple(state) + (fin0,)
        elif config.actuator_rate_limit_degps > 0.0:
            self._mode = _RATE
        else:
            self._mode = _IDEAL
        state_derivative(0.0, state, fin0, p)            # validates the initial state
        self._x = state
        self._k = 0
        self._t = 0.0
        self._fin_cmd_raw = fin0
        self._fin_held = fin0           # limited command held over the last interval
        self._fin_act = fin0            # rate mode: actuator output at t_k
        self._fin_rate = 0.0            # rate mode: actuator rate at t_k (left limit)
        self._sample: PlantSample | None = None

        self._b0_fn = b0_fn             # None: live nominal a4 from the sample's q̄

        self._pitch_std = config.pitch_noise_std_rad
        self._rate_std = config.rate_noise_std_radps
        self._noisy = self._pitch_std > 0.0 or self._rate_std > 0.0
        self._rng = (np.random.Generator(np.random.PCG64(config.noise_seed))
                     if self._noisy else None)
        self._noise_buf: list[float] = []
        self._noise_pos = 0
        self._noise = (0.0, 0.0)
        self._draw_noise()

        self._warnings: list[str] = []
        self._box_pending = {'alpha', 'Mach', 'altitude'}     # not yet warned about
        self._check_box()

    # -- construction helpers ------------------------------------------------------------
    def _initial_state(self, initial, initial_fin_rad):
        cfg = self.config
        if isinstance(initial, InitialCondition):
            if initial_fin_rad is not None:
                raise ValueError('initial_fin_rad is only for a raw initial state; use '
                                 'InitialCondition.fin_deg with trim false')
            theta = initial.flight_path_rad
            if initial.trim:
                tp = trim(initial.altitude_m, initial.speed_mps, theta, self.vehicle, cfg.earth,
                          cfg.mass_scale, cfg.inertia_scale)
                self.trim_point = tp
                alpha, fin0 = tp.alpha_rad, tp.fin_rad
            else:
                alpha, fin0 = initial.alpha_rad, initial.fin_rad
            return (initial.speed_mps, theta, 0.0, theta + alpha, initial.altitude_m), fin0
        state = tuple(float(v) for v in initial)
        if len(state) != 5:
            raise ValueError(f'initial state must be (V, theta, omega, phi, h), got {len(state)} '
                             'values')
        speed, theta, omega, phi, _h = state
        if initial_fin_rad is None:
            fin0 = moment_trim_fin_rad(phi - theta, omega, speed, self.vehicle)
        else:
            fin0 = float(initial_fin_rad)
        if not math.isfinite(fin0):
            raise ValueError(f'initial fin {fin0!r} rad is not finite')
        return state, fin0

    # -- per-step machinery --------------------------------------------------------------
    def _draw_noise(self) -> None:
        """Two normals per sample, pitch then rate, in a fixed order (reproducible runs)."""
        if not self._noisy:
            return
        if self._noise_pos + 2 > len(self._noise_buf):
            self._noise_buf = self._rng.standard_normal(_NOISE_BLOCK).tolist()
            self._noise_pos = 0
        i = self._noise_pos
        buf = self._noise_buf
        self._noise = (self._pitch_std * buf[i], self._rate_std * buf[i + 1])
        self._noise_pos = i + 2

    def _check_box(self) -> None:
        """Record one warning per quantity (α, Mach, altitude) when it first leaves the box."""
        pending = self._box_pending
        if not pending:
            return
        x = self._x
        alpha = x[3] - x[1]
        h = x[4]
        mach = x[0] / speed_of_sound_mps(h) if 'Mach' in pending else FIT_MACH_RANGE[0]
        new = (('alpha' in pending
                and not FIT_ALPHA_RANGE_RAD[0] <= alpha <= FIT_ALPHA_RANGE_RAD[1])
               or ('Mach' in pending and not FIT_MACH_RANGE[0] <= mach <= FIT_MACH_RANGE[1])
               or ('altitude' in pending
                   and not FIT_ALTITUDE_RANGE_M[0] <= h <= FIT_ALTITUDE_RANGE_M[1]))
        if not new:
            return
        for text in validity_violations(alpha, mach, h):
            key = text.split(' ', 1)[0]            # 'alpha', 'Mach' or 'altitude'
            if key in pending:
                pending.discard(key)
                self._warnings.append(f't = {self._t:.3f} s: left the winged-cone fit box: '
                                      f'{text}')

    def step(self, fin_cmd_rad: float) -> None:
        """Advance from t_k to t_{k+1} with the fin command held (limited to ±fin limit)."""
        try:
            finite = math.isfinite(fin_cmd_rad)
        except TypeError:
            finite = False
        if not finite:
            raise ValueError(f'fin command {fin_cmd_rad!r} rad is not a finite number')
        u = saturate_fin(fin_cmd_rad, self._limit)
        x = self._x
        t0 = self._t
        h = self._h
        n = self._substeps
        p = self.params
        mode = self._mode
        if mode is _IDEAL:
            for i in range(n):
                x = _rk4_5(t0 + i * h, x, h, u, u, u, p)
        elif mode is _LAG:
            for i in range(n):
                x = _rk4_6(t0 + i * h, x, h, u, p)
        else:
            x = self._step_rate_limited(x, t0, u)
        self._x = x
        self._k += 1
        self._t = self._k * self.sample_time_s
        self._fin_cmd_raw = fin_cmd_rad
        self._fin_held = u
        self._sample = None
        self._draw_noise()
        self._check_box()

    def _step_rate_limited(self, x, t0, u):
        """Fin ramps from δ_k to u at the rate limit, then holds; split at the arrival time."""
        T = self.sample_time_s
        rate = self.params.actuator_rate_limit_radps
        start = self._fin_act
        delta = u - start
        t_arrive = abs(delta) / rate
        slope = math.copysign(rate, delta)
        p = self.params
        n = self._substeps
        segments = []            # (from, to, c0, s): fin(τ) = c0 + s τ, τ measured from t_k
        if t_arrive > 0.0:
            segments.append((0.0, min(t_arrive, T), start, slope))
        if t_arrive < T:
            segments.append((t_arrive, T, u, 0.0))
        for a, b, c0, s in segments:
            m = max(1, math.ceil(n * (b - a) / T - 1e-9))
            h = (b - a) / m
            for i in range(m):
                ta = a + i * h
                if s:
                    x = _rk4_5(t0 + ta, x, h, c0 + s * ta, c0 + s * (ta + 0.5 * h),
                               c0 + s * (ta + h), p)
                else:
                    x = _rk4_5(t0 + ta, x, h, c0, c0, c0, p)
        if t_arrive >= T:
            self._fin_act = start + slope * T
            self._fin_rate = slope if delta else 0.0
        else:
            self._fin_act = u
            self._fin_rate = 0.0
        return x

    # -- outputs ---------------------------------------------------------------------------
    def sample(self) -> PlantSample:
        """The sample at the current t_k (computed once per step, then cached)."""
        s = self._sample
        if s is not None:
            return s
        x = self._x
        t = self._t
        p = self.params
        mode = self._mode
        if mode is _RATE:
            fin_input = self._fin_act
            d = state_derivative(t, x, fin_input, p)
            fin_applied, fin_rate = fin_input, self._fin_rate
        elif mode is _LAG:
            d = state_derivative(t, x, self._fin_held, p)
            fin_applied, fin_rate = saturate_fin(x[5], self._limit), d[5]
        else:
            fin_applied = self._fin_held
            d = state_derivative(t, x, fin_applied, p)
            fin_rate = 0.0
        speed, theta, omega, phi, h = x[0], x[1], x[2], x[3], x[4]
        rho, sound = density_and_speed_of_sound(h)
        qbar = dynamic_pressure_pa(rho, speed)
        b0 = (fin_effectiveness_radps2(qbar, self.vehicle) if self._b0_fn is None
              else self._b0_fn(t, speed, h))
        omega_dot = d[2]
        noise_pitch, noise_rate = self._noise
        s = PlantSample(self._k, t, phi + noise_pitch, omega + noise_rate, self._fin_cmd_raw,
                        fin_applied, fin_rate, speed, theta, h, omega, phi, phi - theta,
                        qbar, speed / sound,
                        disturbance_moment_nm(t, p), omega_dot, b0,
                        omega_dot - b0 * fin_applied)
        self._sample = s
        return s

    @property
    def k(self) -> int:
        return self._k

    @property
    def t_s(self) -> float:
        return self._t

    @property
    def state(self) -> tuple[float, ...]:
        """(V, θ, ω, φ, h[, δ_a]) at t_k."""
        return self._x

    @property
    def fin_limit_rad(self) -> float:
        return self._limit

    @property
    def warnings(self) -> list[str]:
        """Fit-box warnings, at most one per quantity (α, Mach, altitude), with the time."""
        return list(self._warnings)
