"""The observer's input gain b0 = a4 of eq. (15) as parameters: what a node receives (ROS-free).

The design schedule (:mod:`hsv_design.schedule`) computes a4 at the feature points along the
nominal trajectory; the ESO and the controllers (through the ESO's estimate, which carries it)
use the same b0, so it travels as data: :class:`B0Config` (ROS parameters) compiles to the
kernels' :class:`B0Table`, evaluated by :func:`hsv_msgs_py.kernels.b0_radps2`. No node needs
the plant model or the atmosphere for it: live mode takes the dynamic pressure the plant
reports. The a4 values and the live gain are facts of the vehicle and of its design, so they
have no default here: a node gets them from the run's parameters (``hsv-run`` always passes
them) and stops with one line naming the one that is missing.
"""
from __future__ import annotations

import dataclasses

from hsv_msgs_py.config import REQUIRED, ConfigError, param, strictly_increasing, validate
from hsv_msgs_py.kernels import B0_LIVE, B0_SCHEDULE, B0Table, as_float_array

__all__ = ['B0Config', 'compile_b0']


@dataclasses.dataclass(frozen=True)
class B0Config:
    """b0 = a4 as parameters; build it from the design with ``DesignSchedule.b0_config()``
    (``a4_radps2`` and ``live_gain_per_pa`` are required: keyword arguments without a default).

    ``source: schedule``: a4 interpolated linearly in time between ``feature_times_s`` (constant
    outside); ``source: live``: a4 = ``live_gain_per_pa`` · q̄ from the plant's live dynamic
    pressure (S c̄ c_e / J_z of the nominal vehicle).
    """

    source: str = param('schedule', doc="'schedule' (a4 of the feature points, interpolated in "
                                        "time) or 'live' (a4 from the live q-bar)",
                        choices=('schedule', 'live'))
    feature_times_s: tuple[float, ...] = param((0.0,), unit='s', doc='times of the a4 values, '
                                               'strictly increasing', lo=0.0)
    a4_radps2: tuple[float, ...] = param(REQUIRED, unit='1/s^2',
                                         doc='a4 at the feature times', lo=0.0, lo_open=True)
    live_gain_per_pa: float = param(REQUIRED, unit='1/(s^2 Pa)',
                                    doc='S c-bar c_e / J_z: a4 per pascal of q-bar (live)',
                                    lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        validate(self)
        times = self.feature_times_s
        if not times or len(times) != len(self.a4_radps2):
            raise ConfigError(f'feature_times_s ({len(times)} values) and a4_radps2 '
                              f'({len(self.a4_radps2)} values) must be non-empty and of equal '
                              'length')
        strictly_increasing('feature_times_s', times)


def compile_b0(cfg: B0Config) -> B0Table:
    """The kernels' table of ``cfg``."""
    return B0Table(B0_LIVE if cfg.source == 'live' else B0_SCHEDULE,
                   as_float_array(cfg.feature_times_s), as_float_array(cfg.a4_radps2),
                   float(cfg.live_gain_per_pa))
