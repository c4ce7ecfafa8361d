"""The reference step both the ROS reference node and the offline runner call (ROS-free)."""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, validate

from hsv_reference.profiles import ReferenceConfig, ReferenceSample, make_profile


@dataclasses.dataclass(frozen=True)
class ReferenceNodeConfig:
    """What the reference node needs (ROS parameters of node ``reference``)."""

    reference: ReferenceConfig = param(ReferenceConfig(), doc='pitch reference profile')
    initial_pitch_rad: float = param(0.0, unit='rad', doc='phi_0: the trim pitch at t = 0 '
                                     '(derived from the scenario by the run tools)',
                                     lo=-1.5, hi=1.5)

    def __post_init__(self) -> None:
        validate(self)


class ReferenceOutput(NamedTuple):
    sample: ReferenceSample
    raw: bytes


class ReferenceCore:
    """φ_r, φ̇_r, φ̈_r at the stamp of each sample."""

    def __init__(self, cfg: ReferenceNodeConfig) -> None:
        self.profile = make_profile(cfg.reference, cfg.initial_pitch_rad)

    def on_sample(self, t_ns: int) -> ReferenceOutput:
        s = self.profile.sample(T.seconds(t_ns))
        return ReferenceOutput(s, T.REFERENCE_CODEC.encode(t_ns, s.phi_rad, s.phi_dot_radps,
                                                           s.phi_ddot_radps2))
