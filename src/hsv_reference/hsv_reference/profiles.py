"""Pitch reference profiles φ_r(t) with analytic derivatives (ROS-free).

Every profile is a :class:`Profile`: its compiled data
(:class:`~hsv_reference.kernels.ReferenceParams`, evaluated by
:func:`~hsv_reference.kernels.reference_sample`, the one implementation of the shapes below),
``sample(t_s) -> ReferenceSample(phi_rad, phi_dot_radps, phi_ddot_radps2)`` and
``duration_hint_s`` (the time after which nothing more happens). The controllers need φ_r, φ̇_r
and φ̈_r: backstepping eqs. (21)-(24) use φ̇_r and φ̈_r, ADRC eq. (36) uses φ_r and φ̇_r.

Three kinds:

* :func:`reentry_profile` – the 150 s reentry reference (docs/model.md, "The pitch reference")::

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

import csv
import dataclasses
import math
import os
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from hsv_msgs_py.config import ConfigError, param, validate
from hsv_msgs_py.kernels import as_float_array
from hsv_reference.kernels import (
    REF_CSV,
    REF_REENTRY,
    REF_WAYPOINTS,
    ReferenceParams,
    reference_sample,
)
from hsv_reference.kernels import cosine_blend as _cosine_blend_kernel

__all__ = ['ReferenceSample', 'Profile', 'ProfileError', 'cosine_blend', 'reentry_profile',
           'waypoint_profile', 'csv_profile', 'check_waypoints', 'ReferenceConfig',
           'make_profile', 'REENTRY_STEPS_DEG', 'REENTRY_SINE_START_S', 'REENTRY_SINE_PERIOD_S',
           'REENTRY_SINE_AMPLITUDE_DEG', 'REENTRY_DURATION_S', 'CSV_MIN_ROWS']

# The reentry profile (docs/model.md, "The pitch reference").
REENTRY_STEPS_DEG = ((20.0, 3.0), (60.0, -5.0), (100.0, 2.0))  # (blend start [s], amplitude [deg])
REENTRY_SINE_START_S = 120.0
REENTRY_SINE_PERIOD_S = 15.0
REENTRY_SINE_AMPLITUDE_DEG = 1.5
REENTRY_DURATION_S = 150.0

CSV_MIN_ROWS = 4             # a not-a-knot cubic needs 4 knots to be a genuine cubic
CSV_TIME_COLUMN = 'time_s'
CSV_PITCH_COLUMN = 'pitch_deg'
_WAYPOINT_GAP_SLACK_S = 1e-9  # rounding slack when a move starts exactly where the last ended
_EMPTY = np.zeros(0)
_EMPTY_COEFFS = np.zeros((0, 4))


class ProfileError(ConfigError):
    """A profile's data (waypoints, CSV file) is not usable. The message is one line."""


class ReferenceSample(NamedTuple):
    """φ_r [rad], φ̇_r [rad/s], φ̈_r [rad/s²] at one time."""

    phi_rad: float
    phi_dot_radps: float
    phi_ddot_radps2: float


def cosine_blend(x_s: float, transition_s: float) -> tuple[float, float, float]:
    """S, dS/dt [1/s], d²S/dt² [1/s²] of the cosine blend at ``x_s = t − t0`` (the kernel)."""
    return _cosine_blend_kernel(float(x_s), float(transition_s))


@dataclasses.dataclass(frozen=True)
class Profile:
    """A pitch reference: its kernel data and what it is (``describe``)."""

    params: ReferenceParams
    duration_hint_s: float
    describe: str

    def sample(self, t_s: float) -> ReferenceSample:
        """φ_r, φ̇_r, φ̈_r at ``t_s`` (one kernel call)."""
        return ReferenceSample(*reference_sample(self.params, float(t_s)))

    def __repr__(self) -> str:
        return self.describe


def _params(kind: int, phi0_rad: float = 0.0, transition_s: float = 1.0,
            **arrays) -> ReferenceParams:
    base = dict(kind=kind, phi0_rad=float(phi0_rad), transition_s=float(transition_s),
                step_t0_s=_EMPTY, step_amp_rad=_EMPTY, sine_start_s=math.inf, sine_amp_rad=0.0,
                sine_rate_radps=0.0, sine_ramp=False, wp_times_s=_EMPTY, wp_pitch_rad=_EMPTY,
                knots_s=_EMPTY, coeffs=_EMPTY_COEFFS, first_rad=0.0, last_rad=0.0)
    base.update(arrays)
    return ReferenceParams(**base)


def _check_transition(transition_s: float) -> float:
    transition_s = float(transition_s)
    if not (math.isfinite(transition_s) and transition_s > 0.0):
        raise ProfileError(f'transition_s = {transition_s!r} must be a finite time > 0 s')
    return transition_s


def reentry_profile(phi0_rad: float, transition_s: float = 10.0,
                    sine_ramp: bool = False) -> Profile:
    """The 150 s reentry reference around trim pitch ``phi0_rad``; T_r = ``transition_s``."""
    if not math.isfinite(phi0_rad):
        raise ProfileError(f'phi0_rad = {phi0_rad!r} is not finite')
    transition_s = _check_transition(transition_s)
    params = _params(
        REF_REENTRY, phi0_rad, transition_s,
        step_t0_s=as_float_array([t0 for t0, _ in REENTRY_STEPS_DEG]),
        step_amp_rad=as_float_array([math.radians(a) for _, a in REENTRY_STEPS_DEG]),
        sine_start_s=REENTRY_SINE_START_S,
        sine_amp_rad=math.radians(REENTRY_SINE_AMPLITUDE_DEG),
        sine_rate_radps=2.0 * math.pi / REENTRY_SINE_PERIOD_S, sine_ramp=bool(sine_ramp))
    return Profile(params, REENTRY_DURATION_S,
                   f'reentry(phi0_rad={float(phi0_rad)!r}, transition_s={transition_s!r}, '
                   f'sine_ramp={bool(sine_ramp)!r})')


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


def waypoint_profile(points: Sequence[Sequence[float]],
                     transition_s: float = 10.0) -> Profile:
    """Profile through ``points = [(t_s, pitch_rad), ...]``; the move to pitch_i starts at t_i."""
    transition_s = _check_transition(transition_s)
    pts = check_waypoints(points, transition_s)
    times = [t for t, _ in pts]
    params = _params(REF_WAYPOINTS, 0.0, transition_s, wp_times_s=as_float_array(times),
                     wp_pitch_rad=as_float_array([p for _, p in pts]))
    hint = times[-1] + transition_s if len(pts) > 1 else times[0]
    return Profile(params, hint, f'waypoints({list(pts)!r}, transition_s={transition_s!r})')


def csv_profile(path: str | os.PathLike[str]) -> Profile:
    """Not-a-knot cubic spline through the ``time_s,pitch_deg`` CSV at ``path`` (absolute pitch).

    A relative path is relative to the current directory. Outside the table the first/last
    pitch holds with zero derivatives.
    """
    from scipy.interpolate import CubicSpline

    path = os.fspath(path)
    times, pitches = _read_pitch_csv(path)
    spline = CubicSpline(times, [math.radians(p) for p in pitches], bc_type='not-a-knot')
    # Per segment (a, b, c, d): p(dt) = a dt³ + b dt² + c dt + d, dt = t − x_i.
    coeffs = np.ascontiguousarray(np.asarray(spline.c, dtype=np.float64).T)
    params = _params(REF_CSV, 0.0, 1.0, knots_s=as_float_array(spline.x), coeffs=coeffs,
                     first_rad=math.radians(pitches[0]), last_rad=math.radians(pitches[-1]))
    return Profile(params, float(spline.x[-1]), f'csv({path!r})')


def _read_pitch_csv(path: str) -> tuple[list[float], list[float]]:
    """Times [s] and pitches [deg] of a ``time_s,pitch_deg`` CSV, with one-line errors."""
    try:
        handle = open(path, newline='', encoding='utf-8-sig')  # noqa: SIM115 (closed below)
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


@dataclasses.dataclass(frozen=True)
class ReferenceConfig:
    """Pitch reference (YAML ``reference:``)."""

    profile: str = param('reentry', doc="'reentry' (docs/model.md profile), 'waypoints' "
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

    def keys_in_use(self) -> tuple[str, ...]:
        """The keys the chosen profile reads; a value given for another key is an error, and
        the resolved scenario shows only these (see hsv_msgs_py.config)."""
        return _KEYS_IN_USE[self.profile]

    @property
    def waypoint_pairs_deg(self) -> tuple[tuple[float, float], ...]:
        """``((t_s, pitch_deg), ...)`` from the flat list."""
        w = self.waypoints_deg
        return tuple((w[i], w[i + 1]) for i in range(0, len(w), 2))


_KEYS_IN_USE = {'reentry': ('profile', 'transition_s', 'sine_ramp'),
                'waypoints': ('profile', 'transition_s', 'waypoints_deg', 'waypoints_relative'),
                'csv': ('profile', 'csv_file')}


def make_profile(config: ReferenceConfig, phi0_rad: float) -> Profile:
    """The profile ``config`` describes; ``phi0_rad`` is the trim pitch (unused for 'csv')."""
    if config.profile == 'reentry':
        return reentry_profile(phi0_rad, config.transition_s, config.sine_ramp)
    if config.profile == 'waypoints':
        offset = phi0_rad if config.waypoints_relative else 0.0
        points = [(t_s, offset + math.radians(deg)) for t_s, deg in config.waypoint_pairs_deg]
        return waypoint_profile(points, config.transition_s)
    return csv_profile(config.csv_file)
