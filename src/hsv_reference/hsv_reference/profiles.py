"""Pitch reference profiles φ_r(t) with analytic derivatives (ROS-free).

Every profile has ``sample(t_s) -> ReferenceSample(phi_rad, phi_dot_radps, phi_ddot_radps2)``
(plain floats, a few µs per call) and ``duration_hint_s`` (the time after which nothing more
happens, or ``None``). The controllers need φ_r, φ̇_r and φ̈_r: backstepping eqs. (21)-(24) use
φ̇_r and φ̈_r, ADRC eq. (36) uses φ_r and φ̇_r.

Three kinds:

* :func:`reentry_profile` – the 150 s reentry reference of shared/reference/hsv-model.md::

      φ_r(t) = φ0 + 3° S(t;20,T_r) − 5° S(t;60,T_r) + 2° S(t;100,T_r)
               + [t ≥ 120] 1.5° sin(2π (t − 120)/15)

  with the cosine blend S(t;t0,T) = ½ − ½ cos(π (t − t0)/T) on [t0, t0+T], 0 before, 1 after
  (:func:`cosine_blend`). T_r = 10 s is the smooth case, 1 s the "abrupt" one. Continuity,
  stated honestly:

  - φ_r is C0 everywhere (S is continuous, the sine starts at sin 0 = 0);
  - φ̇_r is continuous at the blend ends (S' = 0 there) but **jumps at t = 120 s** by
    +1.5°·2π/15 ≈ 0.01097 rad/s, because the sine starts with its full slope;
  - φ̈_r jumps at the start and the end of every blend, by ±amp·π²/(2 T_r²) (S'' = ±π²/(2T²)
    just inside the ends, 0 outside); it is continuous at t = 120 s (sin'' = 0 there) as long
    as no blend is active then (T_r ≤ 20 s).

  ``sine_ramp=True`` (an option, not the note's formula) multiplies the sine by
  S(t;120,T_r), which makes φ̇_r and φ̈_r continuous at 120 s.

* :func:`waypoint_profile` – hold-and-blend through ``(t_i, pitch_i)`` waypoints, C1.
  Semantics: the move from pitch_{i−1} to pitch_i **starts at t_i** and takes
  ``transition_s`` (the same cosine S blend), so it ends at t_i + transition_s; the first
  waypoint's pitch holds for all t before t_1 (in particular before t_0). Thus
  ``waypoint_profile([(0, φ0), (20, φ0+3°), (60, φ0−2°), (100, φ0)], T_r)`` equals the
  reentry profile without its sine. Moves may not overlap: t_{i+1} − t_i ≥ transition_s for
  every i ≥ 1 (t_1 > t_0 suffices for the first, which has no move). φ̈_r jumps at the blend
  ends as above.

* :func:`csv_profile` – a sampled ``time_s,pitch_deg`` table (absolute pitch in degrees,
  header required, other columns ignored, blank lines skipped, at least 4 rows, strictly
  increasing time) through a scipy ``CubicSpline`` with the **not-a-knot** end condition
  (scipy's default: best interior accuracy, reproduces cubics exactly). Outside the table
  the first/last pitch holds with zero derivatives, so φ̇_r jumps at the table ends unless the
  data are flat there; φ̈_r is continuous inside (C2 spline).

:class:`ReferenceConfig` is the YAML ``reference:`` section and :func:`make_profile` builds the
profile it describes around the trim pitch φ0.
"""
from __future__ import annotations

import bisect
import csv
import dataclasses
import math
import os
from typing import NamedTuple, Protocol, Sequence

from hsv_msgs_py.config import ConfigError, param, validate

__all__ = ['ReferenceSample', 'Profile', 'ProfileError', 'cosine_blend', 'ReentryProfile',
           'WaypointProfile', 'CsvProfile', 'reentry_profile', 'waypoint_profile',
           'csv_profile', 'check_waypoints', 'ReferenceConfig', 'make_profile',
           'REENTRY_STEPS_DEG', 'REENTRY_SINE_START_S', 'REENTRY_SINE_PERIOD_S',
           'REENTRY_SINE_AMPLITUDE_DEG', 'REENTRY_DURATION_S', 'CSV_MIN_ROWS']

# Reentry profile of shared/reference/hsv-model.md (last section).
REENTRY_STEPS_DEG = ((20.0, 3.0), (60.0, -5.0), (100.0, 2.0))  # (blend start [s], amplitude [deg])
REENTRY_SINE_START_S = 120.0
REENTRY_SINE_PERIOD_S = 15.0
REENTRY_SINE_AMPLITUDE_DEG = 1.5
REENTRY_DURATION_S = 150.0

CSV_MIN_ROWS = 4             # a not-a-knot cubic needs 4 knots to be a genuine cubic
CSV_TIME_COLUMN = 'time_s'
CSV_PITCH_COLUMN = 'pitch_deg'
_WAYPOINT_GAP_SLACK_S = 1e-9  # rounding slack when a move starts exactly where the last ended


class ProfileError(ConfigError):
    """A profile's data (waypoints, CSV file) is not usable. The message is one line."""


class ReferenceSample(NamedTuple):
    """φ_r [rad], φ̇_r [rad/s], φ̈_r [rad/s²] at one time."""

    phi_rad: float
    phi_dot_radps: float
    phi_ddot_radps2: float


class Profile(Protocol):
    """What every reference profile offers."""

    duration_hint_s: float | None

    def sample(self, t_s: float) -> ReferenceSample:  # pragma: no cover - protocol
        ...


def cosine_blend(x_s: float, transition_s: float) -> tuple[float, float, float]:
    """S, dS/dt [1/s], d²S/dt² [1/s²] of the cosine blend at ``x_s = t − t0``.

    S = ½ − ½ cos(π x/T) for 0 < x < T, 0 for x ≤ 0, 1 for x ≥ T (shared/reference/hsv-model.md).
    """
    if x_s <= 0.0:
        return 0.0, 0.0, 0.0
    if x_s >= transition_s:
        return 1.0, 0.0, 0.0
    rate = math.pi / transition_s
    arg = rate * x_s
    return 0.5 - 0.5 * math.cos(arg), 0.5 * rate * math.sin(arg), 0.5 * rate * rate * math.cos(arg)


def _check_transition(transition_s: float) -> float:
    transition_s = float(transition_s)
    if not (math.isfinite(transition_s) and transition_s > 0.0):
        raise ProfileError(f'transition_s = {transition_s!r} must be a finite time > 0 s')
    return transition_s


class ReentryProfile:
    """The reentry reference (see the module docstring); build it with :func:`reentry_profile`."""

    __slots__ = ('phi0_rad', 'transition_s', 'sine_ramp', 'duration_hint_s', '_steps_rad',
                 '_sine_amp_rad', '_sine_rate_radps')

    def __init__(self, phi0_rad: float, transition_s: float, sine_ramp: bool = False) -> None:
        if not math.isfinite(phi0_rad):
            raise ProfileError(f'phi0_rad = {phi0_rad!r} is not finite')
        self.phi0_rad = float(phi0_rad)
        self.transition_s = _check_transition(transition_s)
        self.sine_ramp = bool(sine_ramp)
        self.duration_hint_s = REENTRY_DURATION_S
        self._steps_rad = tuple((t0, math.radians(deg)) for t0, deg in REENTRY_STEPS_DEG)
        self._sine_amp_rad = math.radians(REENTRY_SINE_AMPLITUDE_DEG)
        self._sine_rate_radps = 2.0 * math.pi / REENTRY_SINE_PERIOD_S

    def __repr__(self) -> str:
        return (f'ReentryProfile(phi0_rad={self.phi0_rad!r}, transition_s={self.transition_s!r}, '
                f'sine_ramp={self.sine_ramp!r})')

    def sample(self, t_s: float) -> ReferenceSample:
        """φ_r, φ̇_r, φ̈_r at ``t_s``."""
        phi = self.phi0_rad
        phi_dot = 0.0
        phi_ddot = 0.0
        big_t = self.transition_s
        for t0, amp in self._steps_rad:
            x = t_s - t0
            if x <= 0.0:
                break  # steps are sorted by start time
            if x >= big_t:
                phi += amp  # blend complete (S = 1, S' = S'' = 0)
                continue
            s, ds, dds = cosine_blend(x, big_t)
            phi += amp * s
            phi_dot += amp * ds
            phi_ddot += amp * dds
        if t_s >= REENTRY_SINE_START_S:
            x = t_s - REENTRY_SINE_START_S
            amp = self._sine_amp_rad
            rate = self._sine_rate_radps
            sn = math.sin(rate * x)
            cs = math.cos(rate * x)
            psi, dpsi, ddpsi = amp * sn, amp * rate * cs, -amp * rate * rate * sn
            if self.sine_ramp:
                w, dw, ddw = cosine_blend(x, big_t)
                psi, dpsi, ddpsi = (w * psi, dw * psi + w * dpsi,
                                    ddw * psi + 2.0 * dw * dpsi + w * ddpsi)
            phi += psi
            phi_dot += dpsi
            phi_ddot += ddpsi
        return ReferenceSample(phi, phi_dot, phi_ddot)


def reentry_profile(phi0_rad: float, transition_s: float = 10.0,
                    sine_ramp: bool = False) -> ReentryProfile:
    """The 150 s reentry reference around trim pitch ``phi0_rad``; T_r = ``transition_s``."""
    return ReentryProfile(phi0_rad, transition_s, sine_ramp)


def check_waypoints(points: Sequence[Sequence[float]],
                    transition_s: float) -> tuple[tuple[float, float], ...]:
    """Validated ``((t_s, pitch_rad), ...)``; :class:`ProfileError` names the bad waypoint.

    Waypoint indices in messages are 0-based. Rules: at least one waypoint, finite values,
    strictly increasing times, and t_{i+1} − t_i ≥ transition_s for i ≥ 1 (moves do not overlap).
    """
    transition_s = _check_transition(transition_s)
    out: list[tuple[float, float]] = []
    for i, point in enumerate(points):
        try:
            t_s, pitch = (float(v) for v in point)
        except (TypeError, ValueError):
            raise ProfileError(f'waypoint {i} = {point!r} is not a (time_s, pitch) pair of '
                               'numbers') from None
        if not (math.isfinite(t_s) and math.isfinite(pitch)):
            raise ProfileError(f'waypoint {i} = ({t_s!r}, {pitch!r}) is not finite')
        if out:
            t_prev = out[-1][0]
            if t_s <= t_prev:
                raise ProfileError(f'waypoint {i} (t = {t_s:g} s) is not after waypoint {i - 1} '
                                   f'(t = {t_prev:g} s): times must increase strictly')
            if i >= 2 and t_s - t_prev < transition_s - _WAYPOINT_GAP_SLACK_S:
                raise ProfileError(f'waypoint {i} (t = {t_s:g} s) starts its move '
                                   f'{t_s - t_prev:g} s after waypoint {i - 1} (t = {t_prev:g} s) '
                                   f'started its own, less than transition_s = {transition_s:g} '
                                   's: moves overlap')
        out.append((t_s, pitch))
    if not out:
        raise ProfileError('no waypoints: at least one (time_s, pitch) pair is needed')
    return tuple(out)


class WaypointProfile:
    """Hold-and-blend through waypoints (C1); build it with :func:`waypoint_profile`."""

    __slots__ = ('points', 'transition_s', 'duration_hint_s', '_times', '_pitches')

    def __init__(self, points: Sequence[Sequence[float]], transition_s: float) -> None:
        self.transition_s = _check_transition(transition_s)
        self.points = check_waypoints(points, self.transition_s)
        self._times = [p[0] for p in self.points]
        self._pitches = [p[1] for p in self.points]
        self.duration_hint_s = (self._times[-1] + self.transition_s if len(self.points) > 1
                                else self._times[0])

    def __repr__(self) -> str:
        return f'WaypointProfile(points={self.points!r}, transition_s={self.transition_s!r})'

    def sample(self, t_s: float) -> ReferenceSample:
        """φ_r, φ̇_r, φ̈_r at ``t_s``."""
        j = bisect.bisect_right(self._times, t_s)  # number of waypoints with t_i <= t
        if j <= 1:
            return ReferenceSample(self._pitches[0], 0.0, 0.0)
        i = j - 1  # the last move that has started: pitch_{i-1} -> pitch_i from t_i
        base = self._pitches[i - 1]
        step = self._pitches[i] - base
        s, ds, dds = cosine_blend(t_s - self._times[i], self.transition_s)
        return ReferenceSample(base + step * s, step * ds, step * dds)


def waypoint_profile(points: Sequence[Sequence[float]],
                     transition_s: float = 10.0) -> WaypointProfile:
    """Profile through ``points = [(t_s, pitch_rad), ...]``; the move to pitch_i starts at t_i."""
    return WaypointProfile(points, transition_s)


class CsvProfile:
    """Cubic spline through a ``time_s,pitch_deg`` table; build it with :func:`csv_profile`."""

    __slots__ = ('path', 'duration_hint_s', '_knots', '_coeffs', '_first', '_last')

    def __init__(self, path: str | os.PathLike[str]) -> None:
        from scipy.interpolate import CubicSpline

        self.path = os.fspath(path)
        times, pitches = _read_pitch_csv(self.path)
        spline = CubicSpline(times, [math.radians(p) for p in pitches], bc_type='not-a-knot')
        self._knots = [float(x) for x in spline.x]
        # Per segment (a, b, c, d): p(dt) = a dt³ + b dt² + c dt + d, dt = t − x_i.
        self._coeffs = [tuple(float(spline.c[k, i]) for k in range(4))
                        for i in range(len(self._knots) - 1)]
        self._first = ReferenceSample(math.radians(pitches[0]), 0.0, 0.0)
        self._last = ReferenceSample(math.radians(pitches[-1]), 0.0, 0.0)
        self.duration_hint_s = self._knots[-1]

    def __repr__(self) -> str:
        return f'CsvProfile({self.path!r})'

    def sample(self, t_s: float) -> ReferenceSample:
        """φ_r, φ̇_r, φ̈_r at ``t_s`` (first/last pitch held outside the table)."""
        knots = self._knots
        if t_s <= knots[0]:
            return self._first
        if t_s >= knots[-1]:
            return self._last
        i = bisect.bisect_right(knots, t_s) - 1
        a, b, c, d = self._coeffs[i]
        dt = t_s - knots[i]
        return ReferenceSample(((a * dt + b) * dt + c) * dt + d, (3.0 * a * dt + 2.0 * b) * dt + c,
                               6.0 * a * dt + 2.0 * b)


def _read_pitch_csv(path: str) -> tuple[list[float], list[float]]:
    """Times [s] and pitches [deg] of a ``time_s,pitch_deg`` CSV, with one-line errors."""
    try:
        handle = open(path, newline='', encoding='utf-8-sig')
    except OSError as exc:
        raise ProfileError(f'reference CSV {path!r}: cannot open ({exc.strerror})') from None
    with handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise ProfileError(f'reference CSV {path!r}: empty file, expected a header '
                               f'{CSV_TIME_COLUMN},{CSV_PITCH_COLUMN}')
        names = [h.strip() for h in header]
        for col in (CSV_TIME_COLUMN, CSV_PITCH_COLUMN):
            if col not in names:
                raise ProfileError(f'reference CSV {path!r}: missing column {col!r} (header has '
                                   f'{", ".join(repr(n) for n in names)})')
        i_t, i_p = names.index(CSV_TIME_COLUMN), names.index(CSV_PITCH_COLUMN)
        times: list[float] = []
        pitches: list[float] = []
        for row in reader:
            if not any(cell.strip() for cell in row):
                continue
            line = reader.line_num
            values = []
            for col, idx in ((CSV_TIME_COLUMN, i_t), (CSV_PITCH_COLUMN, i_p)):
                cell = row[idx].strip() if idx < len(row) else ''
                try:
                    value = float(cell)
                except ValueError:
                    value = math.nan
                if not math.isfinite(value):
                    raise ProfileError(f'reference CSV {path!r} line {line} column {col!r}: '
                                       f'{cell!r} is not a finite number')
                values.append(value)
            t_s, pitch = values
            if times and t_s <= times[-1]:
                raise ProfileError(f'reference CSV {path!r} line {line}: time_s = {t_s:g} is not '
                                   f'after the previous row ({times[-1]:g}); time must increase '
                                   'strictly')
            times.append(t_s)
            pitches.append(pitch)
    if len(times) < CSV_MIN_ROWS:
        raise ProfileError(f'reference CSV {path!r}: {len(times)} data rows, at least '
                           f'{CSV_MIN_ROWS} are needed for a cubic spline')
    return times, pitches


def csv_profile(path: str | os.PathLike[str]) -> CsvProfile:
    """Not-a-knot cubic spline through the ``time_s,pitch_deg`` CSV at ``path`` (absolute pitch).

    A relative path is relative to the current directory.
    """
    return CsvProfile(path)


@dataclasses.dataclass(frozen=True)
class ReferenceConfig:
    """Pitch reference (YAML ``reference:``)."""

    profile: str = param('reentry', doc="'reentry' (hsv-model.md profile), 'waypoints' "
                         "(waypoints_deg) or 'csv' (csv_file)",
                         choices=('reentry', 'waypoints', 'csv'))
    transition_s: float = param(10.0, unit='s', doc='T_r: duration of each cosine blend '
                                '(10 smooth, 1 abrupt)', lo=0.0, lo_open=True, hi=100.0)
    waypoints_deg: tuple[float, ...] = param(
        (0.0, 0.0, 20.0, 3.0, 60.0, -2.0, 100.0, 0.0), unit='s, deg',
        doc='flat [t0, pitch0, t1, pitch1, ...]; the move to pitch_i starts at t_i')
    waypoints_relative: bool = param(True, doc='waypoint pitches are offsets from the trim '
                                     'pitch phi0 (false: absolute pitch)')
    csv_file: str = param('', doc='time_s,pitch_deg CSV (absolute pitch; relative paths are '
                          'relative to the current directory)')
    sine_ramp: bool = param(False, doc="reentry only: fade the 120 s sine in over transition_s "
                            "(false: the note's formula, whose rate jumps at 120 s)")

    def __post_init__(self) -> None:
        validate(self)
        if len(self.waypoints_deg) % 2:
            raise ConfigError(f'waypoints_deg has {len(self.waypoints_deg)} numbers: expected '
                              'pairs [t0, pitch0, t1, pitch1, ...]')
        if self.profile == 'waypoints':
            try:
                check_waypoints(self.waypoint_pairs_deg, self.transition_s)
            except ProfileError as exc:
                raise ConfigError(f'waypoints_deg: {exc}') from None
        if self.profile == 'csv' and not self.csv_file.strip():
            raise ConfigError("csv_file = '' but profile = 'csv' needs a file")

    @property
    def waypoint_pairs_deg(self) -> tuple[tuple[float, float], ...]:
        """``((t_s, pitch_deg), ...)`` from the flat list."""
        w = self.waypoints_deg
        return tuple((w[i], w[i + 1]) for i in range(0, len(w), 2))


def make_profile(config: ReferenceConfig, phi0_rad: float) -> Profile:
    """The profile ``config`` describes; ``phi0_rad`` is the trim pitch (unused for 'csv')."""
    if config.profile == 'reentry':
        return reentry_profile(phi0_rad, config.transition_s, config.sine_ramp)
    if config.profile == 'waypoints':
        offset = phi0_rad if config.waypoints_relative else 0.0
        points = [(t_s, offset + math.radians(deg)) for t_s, deg in config.waypoint_pairs_deg]
        return waypoint_profile(points, config.transition_s)
    return csv_profile(config.csv_file)
