"""Design schedule along the nominal trajectory: a1..a7 and b0 = a4 at the paper's feature times.

The paper tunes its gains at feature points t = 0, 35, 45, 55, 75, 100, 150 s of the reentry
and interpolates in time (Table 1). Here the NOMINAL trajectory is the translational part of
eq. (1) (V, θ, h) of the **nominal vehicle** (nominal mass and inertia, whatever the plant's
uncertainty), started at the design condition (``design.altitude_m``, ``speed_mps``,
``flight_path_deg``; by default the scenario's initial condition) and flown with the pitch
exactly on the reference, α = φ_r(t) − θ, where the reference starts at the nominal vehicle's
own trim pitch there (:meth:`DesignSchedule.nominal_trim`). It is integrated by the compiled
kernel :func:`hsv_design.kernels.nominal_trajectory` (classical RK4, 0.01 s steps, on the
plant's own state derivative). At each feature time the moment is trimmed (fin with ω̇ = 0 at
that α, ω = 0, no M_gz) and the coefficients of eqs. (3)-(6) are computed there
(docs/model.md, "Design schedule").

So the schedule is a design product that knows nothing of the true plant: a heavier plant trims
at a higher pitch, its run's reference starts there (so the run starts in equilibrium), but its
observer and controllers keep the b0 the nominal design gave them. The nominal trajectory is
always integrated to the last feature time, whatever the run's duration, so a run of any length
is exactly the same-length prefix of a longer one.

:meth:`DesignSchedule.b0_config` exports b0 as data (:class:`hsv_msgs_py.b0.B0Config`): a4 at the
feature times (``b0_source: schedule``) or the live a4 = q̄ S c̄ c_e / J_z (``b0_source: live``).
"""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from hsv_design import kernels as DK
from hsv_design.linearize import LinearCoefficients, fin_effectiveness_radps2, linear_coefficients
from hsv_design.trim import TrimPoint, moment_trim_fin_rad, trim
from hsv_msgs_py.b0 import B0Config
from hsv_msgs_py.config import ConfigError, param, strictly_increasing, validate
from hsv_msgs_py.kernels import as_float_array
from hsv_plant.atmosphere import ALTITUDE_RANGE_M, density_and_speed_of_sound
from hsv_plant.dynamics import PlantConfig, compile_plant, dynamic_pressure_pa, status_message
from hsv_plant.kernels import STATUS_OK
from hsv_plant.vehicle import WingedCone
from hsv_reference.kernels import ReferenceParams, reference_sample

__all__ = ['DesignConfig', 'DesignSchedule', 'ScheduleRow', 'DESIGN_POINT_A4_RADPS2',
           'NOMINAL_A4_PER_PA']

# Check values of the default design (docs/model.md, "Check values"; a test computes both): a4
# at the default design point (33 528 m, 4590 m/s, level) to 6 decimals [1/s²], and
# S c̄ c_e / J_z of the nominal vehicle [1/(s² Pa)] (the live b0 per pascal of q̄) in full.
DESIGN_POINT_A4_RADPS2 = 2.816581
NOMINAL_A4_PER_PA = 2.5112073328336902e-05


@dataclasses.dataclass(frozen=True)
class DesignConfig:
    """Controller design schedule (YAML ``design:``)."""

    b0_source: str = param('schedule', doc="ESO input gain: 'schedule' (a4 at the feature "
                                           "points, interpolated in time) or 'live' (a4 from "
                                           'the live q-bar)', choices=('schedule', 'live'))
    feature_times_s: tuple[float, ...] = param((0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0),
                                               unit='s', doc='feature points of the schedule '
                                               '(paper Table 1), strictly increasing', lo=0.0)
    altitude_m: float = param(33528.0, unit='m', doc='start of the nominal trajectory '
                              '(default: initial.altitude_m)', lo=ALTITUDE_RANGE_M[0],
                              hi=ALTITUDE_RANGE_M[1])
    speed_mps: float = param(4590.0, unit='m/s', doc='start of the nominal trajectory '
                             '(default: initial.speed_mps)', lo=0.0, lo_open=True)
    flight_path_deg: float = param(0.0, unit='deg', doc='start of the nominal trajectory '
                                   '(default: initial.flight_path_deg)', lo=-90.0, hi=90.0)

    def __post_init__(self) -> None:
        validate(self)
        if not self.feature_times_s:
            raise ConfigError('feature_times_s = () must hold at least one time')
        strictly_increasing('feature_times_s', self.feature_times_s)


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


class DesignSchedule:
    """Feature-point schedule of a1..a7 and b0 along the nominal trajectory.

    ``reference`` is the compiled reference profile φ_r(t)
    (:class:`hsv_reference.kernels.ReferenceParams`) of the nominal trajectory, which starts at
    :meth:`nominal_trim`'s pitch.
    """

    def __init__(self, design: DesignConfig, reference: ReferenceParams,
                 vehicle: WingedCone = WingedCone(), earth: str = 'flat') -> None:
        self.design = design
        self.vehicle = vehicle
        self.earth = earth
        times = [float(t) for t in design.feature_times_s]
        params = compile_plant(PlantConfig(earth=earth), 1.0, vehicle)      # nominal vehicle
        states, status, t_bad = DK.nominal_trajectory(
            params, reference, float(design.speed_mps), math.radians(design.flight_path_deg),
            float(design.altitude_m), as_float_array(times), DK.NOMINAL_STEP_S)
        if status != STATUS_OK:
            raise ValueError('design schedule: ' + status_message(
                status, f'plant state on the nominal trajectory at t = {t_bad:.3f} s')
                + f' (the schedule is integrated to the last feature time, {times[-1]:g} s)')
        states = [tuple(float(v) for v in row) for row in states]

        rows = []
        for t, (speed, theta, h) in zip(times, states):
            alpha = float(reference_sample(reference, t)[0]) - theta
            rho, sound = density_and_speed_of_sound(h)
            rows.append(ScheduleRow(
                t_s=t, altitude_m=h, speed_mps=speed, mach=speed / sound,
                dynamic_pressure_pa=dynamic_pressure_pa(rho, speed), flight_path_rad=theta,
                alpha_rad=alpha, fin_trim_rad=moment_trim_fin_rad(alpha, 0.0, speed, vehicle),
                coefficients=linear_coefficients(h, speed, theta, alpha, 0.0, vehicle, earth)))
        self._rows = tuple(rows)
        self._times = tuple(times)
        self._columns = [tuple(r.coefficients.as_tuple()[i] for r in rows) for i in range(7)]

    @staticmethod
    def nominal_trim(design: DesignConfig, earth: str = 'flat',
                     vehicle: WingedCone = WingedCone()) -> TrimPoint:
        """The nominal vehicle's trim at the design condition (its pitch starts the nominal
        trajectory's reference)."""
        return trim(design.altitude_m, design.speed_mps, math.radians(design.flight_path_deg),
                    vehicle, earth)

    @property
    def feature_times_s(self) -> tuple[float, ...]:
        return self._times

    @property
    def a4_radps2(self) -> tuple[float, ...]:
        """a4 [1/s²] at the feature times."""
        return self._columns[3]

    def coefficients_at(self, t_s: float) -> LinearCoefficients:
        """a1..a7 interpolated linearly in time (for the ADRC tuner)."""
        from hsv_msgs_py.kernels import as_float_array, interp_clamped

        xs = as_float_array(self._times)
        return LinearCoefficients(*(interp_clamped(float(t_s), xs, as_float_array(col))
                                    for col in self._columns))

    def b0_config(self) -> B0Config:
        """The ESO's input gain as data (source, feature times, a4 values, live gain)."""
        return B0Config(source=self.design.b0_source, feature_times_s=self._times,
                        a4_radps2=self.a4_radps2,
                        live_gain_per_pa=fin_effectiveness_radps2(1.0, self.vehicle))

    def table(self) -> tuple[ScheduleRow, ...]:
        """The feature-point rows (t, h, V, Mach, q̄, θ, α, δ_trim, a1..a7)."""
        return self._rows
