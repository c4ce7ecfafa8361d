"""The plant step the ROS plant node calls (ROS-free): kernel calls in, values out.

Per sample k the node publishes ``hsv/measured`` and ``hsv/true_state`` (stamped t_k), then
``/clock`` = t_k; it waits for the fin command stamped t_k, and :meth:`PlantCore.apply` holds it
over [t_k, t_k+1] (limited by σ(δ)δ, eq. 9) and integrates eqs. (1)-(2) to t_k+1 with the plant
kernels (:class:`~hsv_plant.simulator.PlantSimulator`). The offline runner runs the same
kernels in its compiled loop.
"""
from __future__ import annotations

import dataclasses

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import REQUIRED, duration_param, param, sample_rate_param, validate
from hsv_plant.dynamics import PlantConfig
from hsv_plant.simulator import InitialState, PlantSample, PlantSimulator


@dataclasses.dataclass(frozen=True)
class PlantNodeConfig:
    """What the plant node needs (ROS parameters of node ``plant``)."""

    sample_rate_hz: float = sample_rate_param()
    duration_s: float = duration_param()
    initial: InitialState = param(REQUIRED, doc="the state at t = 0, from the run (its trim, "
                                  'when the scenario starts trimmed; required: no default)')
    plant: PlantConfig = param(PlantConfig(), doc='vehicle model options')
    # Start-up wiring and pacing of the node (the core ignores these).
    wait_for_roles: str = param(','.join(T.READY_ROLES), doc='comma-separated roles that must '
                                'announce ready on hsv/run/ready before sample 0')
    measured_subscribers: int = param(len(T.MEASURED.subscribers), doc='subscriptions '
                                      'hsv/measured must have before the start', lo=0, hi=100)
    true_state_subscribers: int = param(1, doc='subscriptions hsv/true_state must have before '
                                        'the start: the recorder, and the ESO when its b0 is '
                                        'live (hsv-run sets it)', lo=0, hi=100)
    startup_timeout_s: float = param(60.0, unit='s', doc='wall time allowed for start-up',
                                     lo=1.0, hi=3600.0)
    clock_every: int = param(1, doc='publish /clock every N samples (1: every sample; '
                             'run.sh --clock-rate HZ sets sample_rate / HZ)', lo=1,
                             hi=1_000_000)
    real_time_factor: float = param(0.0, doc='pace the loop on the wall clock: 1.0 = real '
                                    'time, 2.0 twice as fast, 0 = as fast as possible', lo=0.0,
                                    hi=1e6)
    unrecorded_topics: str = param('', doc=T.UNRECORDED_DOC)

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz, self.duration_s)


class PlantCore:
    """Lock-step plant: :meth:`outputs` of sample k, then :meth:`apply` the command for k."""

    def __init__(self, cfg: PlantNodeConfig) -> None:
        self.cfg = cfg
        self.period_ns = T.sample_time_ns(cfg.sample_rate_hz)
        self.final_step = T.final_step(cfg.duration_s, self.period_ns)
        self.sim = PlantSimulator(cfg.plant, T.seconds(self.period_ns), cfg.initial)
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

    def outputs(self) -> PlantSample:
        """The sample at t_k (measured values and the true state)."""
        return self.sim.sample()

    def apply(self, fin_cmd_rad: float) -> None:
        """Hold ``fin_cmd_rad`` (saturated by the plant) over [t_k, t_k+1] and integrate."""
        self.sim.step(fin_cmd_rad)

    def new_warnings(self) -> list[str]:
        """Validity-box warnings not reported yet."""
        out = self.sim.warnings[self._warned:]
        self._warned = len(self.sim.warnings)
        return list(out)
