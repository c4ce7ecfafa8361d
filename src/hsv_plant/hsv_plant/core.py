"""The plant step both the ROS plant node and the offline runner call (ROS-free).

Per sample k the core publishes, in this order, ``/clock`` = t_k, ``hsv/true_state`` and
``hsv/measured`` (all stamped t_k), then waits for the fin command stamped t_k, applies σ(δ)δ
(eq. 9) with a zero-order hold and integrates eqs. (1)-(2) to t_k+1 (:class:`PlantSimulator`).
"""
from __future__ import annotations

import dataclasses
import operator
from typing import NamedTuple

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, validate

from hsv_plant.dynamics import PlantConfig
from hsv_plant.schedule import B0Schedule
from hsv_plant.simulator import InitialCondition, PlantSample, PlantSimulator


@dataclasses.dataclass(frozen=True)
class PlantNodeConfig:
    """What the plant node needs (ROS parameters of node ``plant``)."""

    sample_rate_hz: float = param(100.0, unit='Hz', doc='loop sample rate', lo=1.0, hi=1e4)
    duration_s: float = param(150.0, unit='s', doc='run length: the last sample is at this time',
                              lo=0.0, lo_open=True, hi=1e5)
    initial: InitialCondition = param(InitialCondition(), doc='initial flight condition')
    plant: PlantConfig = param(PlantConfig(), doc='vehicle model options')
    b0: B0Schedule = param(B0Schedule(), doc='b0 used to report the true lumped disturbance')
    # Start-up wiring of the node (the core ignores these).
    wait_for_roles: str = param('reference,eso,controller,recorder', doc='comma-separated roles '
                                'that must announce ready on hsv/run/ready before sample 0')
    measured_subscribers: int = param(len(T.MEASURED.subscribers), doc='subscriptions '
                                      'hsv/measured must have before the start', lo=0, hi=100)
    startup_timeout_s: float = param(60.0, unit='s', doc='wall time allowed for start-up',
                                     lo=1.0, hi=3600.0)

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz, self.duration_s)


_TRUE_STATE = operator.attrgetter(*T.TRUE_STATE_FIELDS)


class PlantOutputs(NamedTuple):
    k: int
    t_ns: int
    sample: PlantSample
    clock_raw: bytes
    true_state_raw: bytes
    measured_raw: bytes


class PlantCore:
    """Lock-step plant: :meth:`outputs` of sample k, then :meth:`apply` the command for k."""

    def __init__(self, cfg: PlantNodeConfig) -> None:
        self.cfg = cfg
        self.period_ns = T.sample_time_ns(cfg.sample_rate_hz)
        self.final_step = round(cfg.duration_s * T.NS_PER_S / self.period_ns)
        self.sim = PlantSimulator(cfg.plant, T.seconds(self.period_ns), cfg.initial,
                                  b0_fn=cfg.b0.b0)
        self._warned = 0

    @property
    def k(self) -> int:
        return self.sim.k

    @property
    def t_ns(self) -> int:
        return T.stamp_ns(self.sim.k, self.period_ns)

    @property
    def done(self) -> bool:
        """True once the final sample's outputs exist (no further step is taken)."""
        return self.sim.k >= self.final_step

    def outputs(self) -> PlantOutputs:
        s = self.sim.sample()
        t_ns = self.t_ns
        return PlantOutputs(
            s.k, t_ns, s, T.CLOCK_CODEC.encode(t_ns),
            T.TRUE_STATE_CODEC.encode(t_ns, _TRUE_STATE(s)),
            T.MEASURED_CODEC.encode(t_ns, (s.pitch_measured_rad, s.fin_applied_rad),
                                    (s.pitch_rate_measured_radps, s.fin_rate_radps)))

    def apply(self, fin_cmd_rad: float) -> None:
        """Hold ``fin_cmd_rad`` (saturated by the plant) over [t_k, t_k+1] and integrate."""
        self.sim.step(fin_cmd_rad)

    def new_warnings(self) -> list[str]:
        """Validity-box warnings not reported yet."""
        out = self.sim.warnings[self._warned:]
        self._warned = len(self.sim.warnings)
        return list(out)
