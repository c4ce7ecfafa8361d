"""The initial condition of a run (the scenario's ``initial:`` section) and the plant state it
gives at t = 0 (ROS-free).

A run starts trimmed for the plant's own mass and inertia unless the scenario says otherwise
(``initial.trim: false``, then α and δ are given). The trim is design work (:mod:`hsv_design.trim`),
done once per run by whoever composes it (``hsv_bringup.scenario``); the plant node receives the
resulting state as data (:class:`hsv_plant.simulator.InitialState`, ROS parameters
``initial.*``), and the reference starts at the same pitch.
"""
from __future__ import annotations

import dataclasses
import math

from hsv_design.trim import TrimPoint, trim
from hsv_msgs_py.config import param, validate
from hsv_plant.atmosphere import ALTITUDE_RANGE_M
from hsv_plant.dynamics import PlantConfig
from hsv_plant.simulator import InitialState
from hsv_plant.vehicle import WingedCone

__all__ = ['InitialCondition', 'initial_state']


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


def initial_state(config: PlantConfig, initial: InitialCondition,
                  vehicle: WingedCone = WingedCone(), trim_point: TrimPoint | None = None
                  ) -> tuple[InitialState, TrimPoint | None]:
    """The plant's state at t = 0 and the trim it came from (None if not trimmed).

    Trimmed (``initial.trim``) for the plant's own mass and inertia (``trim_point`` may pass
    that trim in if already solved): φ = θ + α and the fin of the trim; else α and δ of
    ``initial``. ω = 0. Raises ValueError (one line) when there is no trim.
    """
    theta = initial.flight_path_rad
    tp = None
    if initial.trim:
        tp = trim_point or trim(initial.altitude_m, initial.speed_mps, theta, vehicle,
                                config.earth, config.mass_scale, config.inertia_scale)
        alpha, fin0 = tp.alpha_rad, tp.fin_rad
    else:
        alpha, fin0 = initial.alpha_rad, initial.fin_rad
    return InitialState(speed_mps=float(initial.speed_mps), flight_path_rad=float(theta),
                        pitch_rate_radps=0.0, pitch_rad=float(theta + alpha),
                        altitude_m=float(initial.altitude_m), fin_rad=float(fin0)), tp
