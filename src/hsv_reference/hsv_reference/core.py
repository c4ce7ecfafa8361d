"""The reference step the ROS reference node calls (ROS-free): kernel call in, values out."""
from __future__ import annotations

import dataclasses

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import controllers_param, duration_param, param, sample_rate_param, validate
from hsv_reference.profiles import ReferenceConfig, ReferenceSample, make_profile


@dataclasses.dataclass(frozen=True)
class ReferenceNodeConfig:
    """What the reference node needs (ROS parameters of node ``reference``)."""

    sample_rate_hz: float = sample_rate_param()
    duration_s: float = duration_param()
    reference: ReferenceConfig = param(ReferenceConfig(), doc='pitch reference profile')
    initial_pitch_rad: float = param(0.0, unit='rad', doc='phi_0: the trim pitch at t = 0 '
                                     '(derived from the scenario by the run tools)',
                                     lo=-1.5, hi=1.5)
    unrecorded_topics: str = param('', doc=T.UNRECORDED_DOC)
    controllers: int = controllers_param()

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz, self.duration_s)


class ReferenceCore:
    """φ_r, φ̇_r, φ̈_r at the stamp of each sample
    (:func:`hsv_reference.kernels.reference_sample`)."""

    def __init__(self, cfg: ReferenceNodeConfig) -> None:
        self.profile = make_profile(cfg.reference, cfg.initial_pitch_rad)
        self.period_ns = T.sample_time_ns(cfg.sample_rate_hz)
        self.final_ns = T.final_step(cfg.duration_s, self.period_ns) * self.period_ns

    def on_sample(self, t_ns: int) -> ReferenceSample:
        return self.profile.sample(T.seconds(t_ns))
