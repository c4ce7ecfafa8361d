"""The plant as a Python object over its kernels: the ROS plant node's core and the tests use it.

Discrete-time contract (lock-step, zero-order hold)::

    sim = PlantSimulator(PlantConfig(), 0.01, InitialState(...))
    s0 = sim.sample()            # sample at t_0 (measured pitch and rate, true state)
    sim.step(fin_cmd_rad)        # fin held over [t_0, t_1), fixed-step RK4 (``substeps``)
    s1 = sim.sample()            # sample at t_1 ...

Equations: :mod:`hsv_plant.kernels` (eq. 1 with the fits of eq. 2; the command limited by
σ(δ)δ of eq. 9); the offline runner and the batch engine run the same kernels in a compiled
loop. The fin before the first command is the initial state's (the trim fin of a trimmed start).
``sample()`` gives what is physical at t_k, including ω̇ as the left limit at t_k (the fin of the
interval that ended); the initial state is data (:class:`InitialState`), trimmed by the run when
its scenario asks for that (``hsv_design.initial``).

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
from hsv_msgs_py.config import REQUIRED, param, validate
from hsv_plant import kernels as K
from hsv_plant.atmosphere import ALTITUDE_RANGE_M
from hsv_plant.dynamics import PlantConfig, compile_plant, state_derivative, status_message
from hsv_plant.kernels import PlantSample, PlantState
from hsv_plant.vehicle import BOX_NAMES, FIT_BOX, WingedCone, validity_text

__all__ = ['InitialState', 'PlantSample', 'PlantSimulator', 'NoiseStream', 'predraw_noise',
           'initial_plant_state']

NOISE_BLOCK = 1024                # normals drawn per refill (pitch, rate alternate)
RK4_MAX_STEP_OVER_TAU = 2.5       # RK4 is stable for h/τ < 2.78 on the actuator lag


@dataclasses.dataclass(frozen=True)
class InitialState:
    """The plant's state at t = 0 (SI, radians), as the run gives it (ROS parameters
    ``initial.*`` of node ``plant``): the scenario's initial condition, trimmed for the plant's
    own mass and inertia when it asks for that (``hsv_design.initial.initial_state``, computed
    once for the run: the reference starts at the same pitch)."""

    speed_mps: float = param(REQUIRED, unit='m/s', doc='speed V at t = 0', lo=0.0,
                             lo_open=True)
    flight_path_rad: float = param(REQUIRED, unit='rad', doc='flight-path angle theta at t = 0',
                                   lo=-math.pi / 2, hi=math.pi / 2)
    pitch_rate_radps: float = param(0.0, unit='rad/s', doc='pitch rate omega at t = 0')
    pitch_rad: float = param(REQUIRED, unit='rad', doc='pitch phi = theta + alpha at t = 0',
                             lo=-math.pi, hi=math.pi)
    altitude_m: float = param(REQUIRED, unit='m', doc='geometric altitude at t = 0',
                              lo=ALTITUDE_RANGE_M[0], hi=ALTITUDE_RANGE_M[1])
    fin_rad: float = param(REQUIRED, unit='rad', doc='fin before the first command (the trim '
                           'fin of a trimmed start), within the fin limit', lo=-math.pi / 2,
                           hi=math.pi / 2)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def state(self) -> tuple[float, float, float, float, float]:
        """(V, θ, ω, φ, h)."""
        return (self.speed_mps, self.flight_path_rad, self.pitch_rate_radps, self.pitch_rad,
                self.altitude_m)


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


def initial_plant_state(config: PlantConfig, initial: InitialState | Sequence[float],
                        vehicle: WingedCone = WingedCone(),
                        initial_fin_rad: float | None = None) -> PlantState:
    """The plant state at k = 0.

    ``initial`` is an :class:`InitialState` (its fin is the one held before the first command)
    or a raw state (V, θ, ω, φ, h), whose fin defaults to the moment trim at its α and ω
    (ω̇ = 0 without M_gz).
    """
    if isinstance(initial, InitialState):
        if initial_fin_rad is not None:
            raise ValueError('initial_fin_rad is only for a raw initial state; an InitialState '
                             'carries its fin_rad')
        x, fin0 = initial.state, initial.fin_rad
    else:
        x = tuple(float(v) for v in initial)
        if len(x) != 5:
            raise ValueError(f'initial state must be (V, theta, omega, phi, h), got {len(x)} '
                             'values')
        fin0 = (K.moment_trim_fin_rad(x[3] - x[1], x[2], x[0], vehicle.chord_m,
                                      vehicle.fin_moment_slope_per_rad)
                if initial_fin_rad is None else float(initial_fin_rad))
        if not math.isfinite(fin0):
            raise ValueError(f'initial fin {fin0!r} rad is not finite')
    if abs(fin0) > math.radians(config.fin_limit_deg):
        raise ValueError(f'initial fin {math.degrees(fin0):.4g} deg exceeds the fin limit '
                         f'{config.fin_limit_deg:g} deg')
    x = tuple(float(v) for v in x)
    return PlantState(0, *x, float(fin0), float(fin0), float(fin0), 0.0)


class PlantSimulator:
    """Fixed-step RK4 plant with ZOH fin, noise and actuator options.

    ``initial`` is an :class:`InitialState` or a raw state (V, θ, ω, φ, h) (see
    :func:`initial_plant_state`).
    """

    def __init__(self, config: PlantConfig, sample_time_s: float,
                 initial: InitialState | Sequence[float], vehicle: WingedCone = WingedCone(),
                 initial_fin_rad: float | None = None) -> None:
        if not isinstance(config, PlantConfig):
            raise TypeError(f'config must be a PlantConfig, not {type(config).__name__}')
        if isinstance(sample_time_s, bool) or not isinstance(sample_time_s, (int, float)) \
                or not (math.isfinite(sample_time_s) and sample_time_s > 0.0):
            raise ValueError(f'sample_time_s = {sample_time_s!r} must be a positive number')
        self.config = config
        self.vehicle = vehicle
        self.sample_time_s = float(sample_time_s)
        self.params = p = compile_plant(config, self.sample_time_s, vehicle)
        if p.actuator == K.ACT_LAG:
            step = self.sample_time_s / config.substeps
            if step / config.actuator_time_constant_s > RK4_MAX_STEP_OVER_TAU:
                raise ValueError(
                    f'plant.actuator_time_constant_s = {config.actuator_time_constant_s!r} s is '
                    f'too short for the RK4 step {step:g} s (needs step/tau <= '
                    f'{RK4_MAX_STEP_OVER_TAU}); raise plant.substeps')
        self._state = initial_plant_state(config, initial, vehicle, initial_fin_rad)
        state_derivative(0.0, self.state, self._state.fin_held_rad, p)   # validates the start
        self._noise = NoiseStream(config)
        self._warnings: list[str] = []
        self._box_seen = 0
        self._sample = self._make_sample()

    def _make_sample(self) -> PlantSample:
        noise_pitch, noise_rate = self._noise.next()
        s, status = K.plant_sample(self.params, self._state, noise_pitch, noise_rate)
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
