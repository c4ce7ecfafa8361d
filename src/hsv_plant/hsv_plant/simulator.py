"""The plant as a Python object over its kernels: the ROS plant node's core and the tests use it.

Discrete-time contract (lock-step, zero-order hold)::

    sim = PlantSimulator(PlantConfig(), 0.01, InitialCondition())
    s0 = sim.sample()            # sample at t_0 (measured pitch and rate, true state)
    sim.step(fin_cmd_rad)        # fin held over [t_0, t_1), fixed-step RK4 (``substeps``)
    s1 = sim.sample()            # sample at t_1 ...

Equations: :mod:`hsv_plant.kernels` (eq. 1 with the fits of eq. 2; the command limited by
σ(δ)δ of eq. 9); the offline runner and the batch engine run the same kernels in a compiled
loop. The fin before the first command is the trim fin. ``sample()`` also gives the true lumped
disturbance of eqs. (7)-(8) as the ESO (eq. 15) with input gain b0 sees it: f = ω̇ − b0 · δ_applied,
where ω̇ is the left limit at t_k (the fin of the interval that ended).

Actuator: ideal (default); first-order lag with optional rate limit (``actuator_time_constant_s``
> 0, the actuator output is a 6th state); or a pure rate limit (time constant 0, rate limit > 0:
the fin ramps towards the command at the limited rate and then holds, integrated piecewise
across the instant it arrives).

Measurement noise: two normals per sample, pitch then rate, from a PCG64 generator seeded with
``noise_seed``, drawn in blocks of 1024 (:class:`NoiseStream`); :func:`predraw_noise` gives the
same numbers for a whole run at once (the compiled loop takes them as an array).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, validate
from hsv_msgs_py.kernels import B0_LIVE, B0Table, as_float_array
from hsv_plant import kernels as K
from hsv_plant.atmosphere import ALTITUDE_RANGE_M
from hsv_plant.dynamics import PlantConfig, compile_plant, state_derivative, status_message
from hsv_plant.kernels import PlantSample, PlantState
from hsv_plant.linearize import fin_effectiveness_radps2
from hsv_plant.trim import TrimPoint, moment_trim_fin_rad, trim
from hsv_plant.vehicle import BOX_NAMES, FIT_BOX, WingedCone, validity_text

__all__ = ['InitialCondition', 'PlantSample', 'PlantSimulator', 'NoiseStream', 'predraw_noise',
           'live_b0_table', 'initial_plant_state']

NOISE_BLOCK = 1024                # normals drawn per refill (pitch, rate alternate)
RK4_MAX_STEP_OVER_TAU = 2.5       # RK4 is stable for h/τ < 2.78 on the actuator lag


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


def live_b0_table(vehicle: WingedCone = WingedCone()) -> B0Table:
    """b0 = a4 = q̄ S c̄ c_e / J_z of the nominal vehicle from the live q̄ (the plant's default
    for reporting the lumped disturbance)."""
    return B0Table(B0_LIVE, as_float_array([0.0]), as_float_array([0.0]),
                   fin_effectiveness_radps2(1.0, vehicle))


class NoiseStream:
    """Measurement noise of sample k = 0, 1, ... in order: (pitch [rad], rate [rad/s])."""

    def __init__(self, config: PlantConfig) -> None:
        self.pitch_std_rad = config.pitch_noise_std_rad
        self.rate_std_radps = config.rate_noise_std_radps
        self.enabled = self.pitch_std_rad > 0.0 or self.rate_std_radps > 0.0
        self._rng = (np.random.Generator(np.random.PCG64(config.noise_seed))
                     if self.enabled else None)
        self._buf: list[float] = []
        self._pos = 0

    def next(self) -> tuple[float, float]:
        if not self.enabled:
            return 0.0, 0.0
        if self._pos + 2 > len(self._buf):
            self._buf = self._rng.standard_normal(NOISE_BLOCK).tolist()
            self._pos = 0
        i = self._pos
        self._pos = i + 2
        return self.pitch_std_rad * self._buf[i], self.rate_std_radps * self._buf[i + 1]


def predraw_noise(config: PlantConfig, n_samples: int) -> np.ndarray:
    """(n_samples, 2) noise of samples 0..n−1 (zeros without noise): the :class:`NoiseStream`
    numbers, drawn at once for the compiled loop."""
    out = np.zeros((n_samples, 2))
    stream = NoiseStream(config)
    if stream.enabled:
        for k in range(n_samples):
            out[k] = stream.next()
    return out


def initial_plant_state(config: PlantConfig, initial: InitialCondition | Sequence[float],
                        vehicle: WingedCone = WingedCone(),
                        initial_fin_rad: float | None = None,
                        trim_point: TrimPoint | None = None
                        ) -> tuple[PlantState, TrimPoint | None]:
    """The plant state at k = 0 and the trim it came from (None if not trimmed).

    ``initial`` is an :class:`InitialCondition` (trimmed for the plant's own mass and inertia
    when ``trim`` is true; ``trim_point`` may pass that trim in if already solved) or a raw
    state (V, θ, ω, φ, h), whose fin defaults to the moment trim at its α and ω.
    """
    tp = None
    if isinstance(initial, InitialCondition):
        if initial_fin_rad is not None:
            raise ValueError('initial_fin_rad is only for a raw initial state; use '
                             'InitialCondition.fin_deg with trim false')
        theta = initial.flight_path_rad
        if initial.trim:
            tp = trim_point or trim(initial.altitude_m, initial.speed_mps, theta, vehicle,
                                    config.earth, config.mass_scale, config.inertia_scale)
            alpha, fin0 = tp.alpha_rad, tp.fin_rad
        else:
            alpha, fin0 = initial.alpha_rad, initial.fin_rad
        x = (initial.speed_mps, theta, 0.0, theta + alpha, initial.altitude_m)
    else:
        x = tuple(float(v) for v in initial)
        if len(x) != 5:
            raise ValueError(f'initial state must be (V, theta, omega, phi, h), got {len(x)} '
                             'values')
        fin0 = (moment_trim_fin_rad(x[3] - x[1], x[2], x[0], vehicle)
                if initial_fin_rad is None else float(initial_fin_rad))
        if not math.isfinite(fin0):
            raise ValueError(f'initial fin {fin0!r} rad is not finite')
    if abs(fin0) > math.radians(config.fin_limit_deg):
        raise ValueError(f'initial fin {math.degrees(fin0):.4g} deg exceeds the fin limit '
                         f'{config.fin_limit_deg:g} deg')
    x = tuple(float(v) for v in x)
    return PlantState(0, *x, float(fin0), float(fin0), float(fin0), 0.0), tp


class PlantSimulator:
    """Fixed-step RK4 plant with ZOH fin, noise, actuator options and the true disturbance.

    ``initial`` is an :class:`InitialCondition` or a raw state (V, θ, ω, φ, h) (see
    :func:`initial_plant_state`). ``b0`` is the observer's input gain table, used only for the
    true lumped disturbance (default: the live nominal a4 = q̄ S c̄ c_e / J_z).
    """

    def __init__(self, config: PlantConfig, sample_time_s: float,
                 initial: InitialCondition | Sequence[float] = InitialCondition(),
                 vehicle: WingedCone = WingedCone(), b0: B0Table | None = None,
                 initial_fin_rad: float | None = None,
                 trim_point: TrimPoint | None = None) -> None:
        if not isinstance(config, PlantConfig):
            raise TypeError(f'config must be a PlantConfig, not {type(config).__name__}')
        if isinstance(sample_time_s, bool) or not isinstance(sample_time_s, (int, float)) \
                or not (math.isfinite(sample_time_s) and sample_time_s > 0.0):
            raise ValueError(f'sample_time_s = {sample_time_s!r} must be a positive number')
        self.config = config
        self.vehicle = vehicle
        self.sample_time_s = float(sample_time_s)
        self.params = p = compile_plant(config, self.sample_time_s, vehicle)
        self.b0 = b0 if b0 is not None else live_b0_table(vehicle)
        if p.actuator == K.ACT_LAG:
            step = self.sample_time_s / config.substeps
            if step / config.actuator_time_constant_s > RK4_MAX_STEP_OVER_TAU:
                raise ValueError(
                    f'plant.actuator_time_constant_s = {config.actuator_time_constant_s!r} s is '
                    f'too short for the RK4 step {step:g} s (needs step/tau <= '
                    f'{RK4_MAX_STEP_OVER_TAU}); raise plant.substeps')
        self._state, self.trim_point = initial_plant_state(config, initial, vehicle,
                                                           initial_fin_rad, trim_point)
        state_derivative(0.0, self.state, self._state.fin_held_rad, p)   # validates the start
        self._noise = NoiseStream(config)
        self._warnings: list[str] = []
        self._box_seen = 0
        self._sample = self._make_sample()

    def _make_sample(self) -> PlantSample:
        noise_pitch, noise_rate = self._noise.next()
        s, status = K.plant_sample(self.params, self.b0, self._state, noise_pitch, noise_rate)
        if status != K.STATUS_OK:
            raise ValueError(status_message(status, f'at t = {self.t_s:.3f} s'))
        mask = K.validity_mask(s.alpha_rad, s.mach, s.altitude_m, FIT_BOX) & ~self._box_seen
        for bit, name in BOX_NAMES:
            if mask & bit:
                self._warnings.append(f't = {s.t_s:.3f} s: left the winged-cone fit box: '
                                      + validity_text(name, s.alpha_rad, s.mach, s.altitude_m))
        self._box_seen |= mask
        return s

    def step(self, fin_cmd_rad: float) -> None:
        """Advance from t_k to t_{k+1} with the fin command held (limited to ±fin limit)."""
        try:
            finite = math.isfinite(fin_cmd_rad)
        except TypeError:
            finite = False
        if not finite:
            raise ValueError(f'fin command {fin_cmd_rad!r} rad is not a finite number')
        new, status = K.plant_step(self.params, self._state, float(fin_cmd_rad))
        if status != K.STATUS_OK:
            raise ValueError(status_message(status, f'step from t = {self.t_s:.3f} s'))
        self._state = new
        self._sample = self._make_sample()

    def sample(self) -> PlantSample:
        """The sample at the current t_k."""
        return self._sample

    @property
    def k(self) -> int:
        return self._state.k

    @property
    def t_s(self) -> float:
        """t_k, the time of sample k's stamp (the plant kernels' time)."""
        return T.seconds(T.stamp_ns(self._state.k, self.params.sample_time_ns))

    @property
    def plant_state(self) -> PlantState:
        """The kernels' state record at t_k."""
        return self._state

    @property
    def state(self) -> tuple[float, ...]:
        """(V, θ, ω, φ, h[, δ_a]) at t_k."""
        s = self._state
        x = (s.speed_mps, s.flight_path_rad, s.pitch_rate_radps, s.pitch_rad, s.altitude_m)
        return x + (s.fin_actuator_rad,) if self.params.actuator == K.ACT_LAG else x

    @property
    def fin_limit_rad(self) -> float:
        return self.params.fin_limit_rad

    @property
    def warnings(self) -> list[str]:
        """Fit-box warnings, at most one per quantity (α, Mach, altitude), with the time."""
        return list(self._warnings)
