"""Design schedule along the nominal trajectory: a1..a7 and b0 = a4 at the paper's feature times.

The paper tunes its gains at feature points t = 0, 35, 45, 55, 75, 100, 150 s of the reentry
and interpolates in time (Table 1). Here the NOMINAL trajectory is the translational part of
eq. (1) (V, θ, h; nominal mass) flown with the pitch exactly on the reference, α = φ_r(t) − θ,
integrated with solve_ivp (DOP853). At each feature time the moment is trimmed (fin with ω̇ = 0
at that α, ω = 0, no M_gz) and the coefficients of eqs. (3)-(6) are computed there.

``b0(t, V, h)`` is the ESO's input gain (eq. 15): the scheduled a4 interpolated linearly in time
(``b0_source: schedule``, constant outside the feature points), or the live
a4 = q̄ S c̄ c_e / J_z from the measured condition (``b0_source: live``), with nominal J_z.
:class:`B0Schedule` carries the same b0 as plain parameters (feature times and a4 values), for a
node that receives it as ROS parameters; :meth:`DesignSchedule.b0_schedule` exports it.
"""
from __future__ import annotations

import dataclasses
import math
from bisect import bisect_right
from typing import Callable, NamedTuple, Sequence

from scipy.integrate import solve_ivp

from hsv_msgs_py.config import ConfigError, param, validate

from hsv_plant.atmosphere import density_and_speed_of_sound, density_kgpm3
from hsv_plant.dynamics import PlantConfig, PlantParameters, dynamic_pressure_pa, state_derivative
from hsv_plant.linearize import LinearCoefficients, fin_effectiveness_radps2, linear_coefficients
from hsv_plant.simulator import InitialCondition
from hsv_plant.trim import moment_trim_fin_rad
from hsv_plant.vehicle import WingedCone

__all__ = ['DesignConfig', 'DesignSchedule', 'ScheduleRow', 'B0Schedule']

_RTOL = 1e-10                    # nominal trajectory tolerances (V, θ, h)
_ATOL = (1e-7, 1e-12, 1e-6)
_MAX_STEP_S = 0.5                # do not step over a 1 s "abrupt" reference transition


@dataclasses.dataclass(frozen=True)
class DesignConfig:
    """Controller design schedule (YAML section ``design:``)."""

    b0_source: str = param('schedule', doc="ESO input gain: 'schedule' (a4 at the feature "
                                           "points, interpolated in time) or 'live' (a4 from "
                                           'the live q-bar)', choices=('schedule', 'live'))
    feature_times_s: tuple[float, ...] = param((0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0),
                                               unit='s', doc='feature points of the schedule '
                                               '(paper Table 1), increasing', lo=0.0)

    def __post_init__(self) -> None:
        validate(self)
        times = self.feature_times_s
        if not times:
            raise ConfigError('feature_times_s = () must hold at least one time')
        for a, b in zip(times[:-1], times[1:]):
            if not b > a:
                raise ConfigError(f'feature_times_s = {list(times)!r} must be strictly '
                                  'increasing')


class ScheduleRow(NamedTuple):
    """One feature point of the nominal trajectory (SI units)."""

    t_s: float
    altitude_m: float
    speed_mps: float
    mach: float
    dynamic_pressure_pa: float
    flight_path_rad: float
    alpha_rad: float
    fin_trim_rad: float
    coefficients: LinearCoefficients


def _interp(ts: Sequence[float], ys: Sequence[float], t: float) -> float:
    """Piecewise-linear in t, constant outside [ts[0], ts[-1]]."""
    if t <= ts[0]:
        return ys[0]
    if t >= ts[-1]:
        return ys[-1]
    i = bisect_right(ts, t) - 1
    w = (t - ts[i]) / (ts[i + 1] - ts[i])
    return ys[i] + w * (ys[i + 1] - ys[i])


def _live_a4(speed_mps: float, altitude_m: float, vehicle: WingedCone) -> float:
    return fin_effectiveness_radps2(dynamic_pressure_pa(density_kgpm3(altitude_m), speed_mps),
                                    vehicle)


_NOMINAL_VEHICLE = WingedCone()
# a4 at the default design point (33 528 m, 4590 m/s): the constant b0 of a default B0Schedule.
_DESIGN_POINT_A4_RADPS2 = round(_live_a4(4590.0, 33_528.0, _NOMINAL_VEHICLE), 6)


@dataclasses.dataclass(frozen=True)
class B0Schedule:
    """The ESO's input gain b0 = a4 as parameters (for a node; no trajectory inside).

    ``source: schedule``: a4 interpolated linearly in time between ``feature_times_s`` (constant
    outside); ``source: live``: a4 = q̄ S c̄ c_e / J_z from the live (V, h), nominal vehicle.
    Build the scheduled values with :meth:`DesignSchedule.b0_schedule`; the default is the
    constant a4 of the default design point.
    """

    source: str = param('schedule', doc="'schedule' (a4 of the feature points, interpolated in "
                                        "time) or 'live' (a4 from the live q-bar)",
                        choices=('schedule', 'live'))
    feature_times_s: tuple[float, ...] = param((0.0,), unit='s', doc='times of the a4 values, '
                                               'increasing', lo=0.0)
    a4_radps2: tuple[float, ...] = param((_DESIGN_POINT_A4_RADPS2,), unit='1/s^2',
                                         doc='a4 at the feature times', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        validate(self)
        times = self.feature_times_s
        if not times or len(times) != len(self.a4_radps2):
            raise ConfigError(f'feature_times_s ({len(times)} values) and a4_radps2 '
                              f'({len(self.a4_radps2)} values) must be non-empty and of equal '
                              'length')
        for a, b in zip(times[:-1], times[1:]):
            if not b > a:
                raise ConfigError(f'feature_times_s = {list(times)!r} must be strictly '
                                  'increasing')

    def b0(self, t_s: float, speed_mps: float, altitude_m: float) -> float:
        """b0 [1/s²] at time t and the live condition (V, h) (the latter used only if live)."""
        if self.source == 'live':
            return _live_a4(speed_mps, altitude_m, _NOMINAL_VEHICLE)
        return _interp(self.feature_times_s, self.a4_radps2, t_s)


class DesignSchedule:
    """Feature-point schedule of a1..a7 and b0 along the nominal trajectory.

    Feature times after ``duration_s`` are not used (a shorter run needs no later points).
    ``pitch_ref_rad(t)`` is the reference pitch φ_r(t) [rad] (a callable, so this module does
    not depend on hsv_reference).
    """

    def __init__(self, design: DesignConfig, initial: InitialCondition,
                 pitch_ref_rad: Callable[[float], float], vehicle: WingedCone = WingedCone(),
                 earth: str = 'flat', duration_s: float = 150.0) -> None:
        if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
                and duration_s >= 0.0):
            raise ValueError(f'duration_s = {duration_s!r} must be a non-negative number')
        times = [float(t) for t in design.feature_times_s if t <= duration_s]
        if not times:
            raise ValueError(f'no design feature time within the duration {duration_s:g} s '
                             f'(feature_times_s = {list(design.feature_times_s)!r})')
        self.design = design
        self.vehicle = vehicle
        self.earth = earth
        params = PlantParameters.from_config(PlantConfig(earth=earth), vehicle)   # nominal

        def rhs(t, y):
            speed, theta, h = y
            alpha = pitch_ref_rad(t) - theta
            fin = moment_trim_fin_rad(alpha, 0.0, speed, vehicle)
            d = state_derivative(t, (speed, theta, 0.0, theta + alpha, h), fin, params)
            return d[0], d[1], d[4]

        y0 = (initial.speed_mps, initial.flight_path_rad, initial.altitude_m)
        if times[-1] > 0.0:
            sol = solve_ivp(rhs, (0.0, times[-1]), y0, method='DOP853', t_eval=times,
                            rtol=_RTOL, atol=_ATOL, max_step=_MAX_STEP_S)
            if sol.status != 0:
                raise ValueError(f'nominal trajectory integration failed: {sol.message}')
            states = [tuple(float(v) for v in sol.y[:, i]) for i in range(len(times))]
        else:
            states = [y0]

        rows = []
        for t, (speed, theta, h) in zip(times, states):
            alpha = float(pitch_ref_rad(t)) - theta
            rho, sound = density_and_speed_of_sound(h)
            rows.append(ScheduleRow(
                t_s=t, altitude_m=h, speed_mps=speed, mach=speed / sound,
                dynamic_pressure_pa=dynamic_pressure_pa(rho, speed), flight_path_rad=theta,
                alpha_rad=alpha, fin_trim_rad=moment_trim_fin_rad(alpha, 0.0, speed, vehicle),
                coefficients=linear_coefficients(h, speed, theta, alpha, 0.0, vehicle, earth)))
        self._rows = tuple(rows)
        self._times = times
        self._columns = [[r.coefficients.as_tuple()[i] for r in rows] for i in range(7)]
        self._a4 = self._columns[3]
        self._live = design.b0_source == 'live'

    @property
    def feature_times_s(self) -> tuple[float, ...]:
        return tuple(self._times)

    def a4_at(self, t_s: float) -> float:
        """Scheduled a4 [1/s²]: linear in time between feature points, constant outside."""
        return _interp(self._times, self._a4, t_s)

    def coefficients_at(self, t_s: float) -> LinearCoefficients:
        """a1..a7 interpolated linearly in time (for the ADRC tuner)."""
        return LinearCoefficients(*(_interp(self._times, col, t_s) for col in self._columns))

    def a4_live(self, speed_mps: float, altitude_m: float) -> float:
        """a4 = q̄ S c̄ c_e / J_z from the live condition (nominal J_z)."""
        return _live_a4(speed_mps, altitude_m, self.vehicle)

    def b0(self, t_s: float, speed_mps: float, altitude_m: float) -> float:
        """The ESO's input gain b0 [1/s²] per ``design.b0_source``."""
        if self._live:
            return self.a4_live(speed_mps, altitude_m)
        return _interp(self._times, self._a4, t_s)

    def b0_schedule(self) -> B0Schedule:
        """The same b0 as parameters (source, feature times, a4 values) for the ESO node."""
        return B0Schedule(source=self.design.b0_source, feature_times_s=tuple(self._times),
                          a4_radps2=tuple(self._a4))

    def table(self) -> tuple[ScheduleRow, ...]:
        """The feature-point rows (t, h, V, Mach, q̄, θ, α, δ_trim, a1..a7)."""
        return self._rows
