"""The observer step the ROS ESO node calls (ROS-free): kernel calls in, values out.

At sample k the core receives the measured pitch y_k and the fin that was applied over
[t_k−1, t_k] (both from the plant's ``hsv/measured``), runs one step of the discrete ESO of
eq. (15) (:func:`hsv_eso.kernels.eso_step`) with the input gain b0 of that interval, and returns
x̂1, x̂2, f̂ at t_k together with b0(t_k), the input gain for the next interval (the controllers
use the same value as a4). At k = 0 it only initialises (:func:`hsv_eso.kernels.eso_init`). The
b0 comes as data (:class:`~hsv_msgs_py.b0.B0Config`): the ESO needs neither the plant model nor
the atmosphere; live b0 takes the dynamic pressure from ``hsv/true_state``.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

from hsv_eso.eso import EsoConfig, eso_gains, eso_init, eso_update
from hsv_msgs_py import topics as T
from hsv_msgs_py.b0 import B0Config, compile_b0
from hsv_msgs_py.config import REQUIRED, controllers_param, param, sample_rate_param, validate
from hsv_msgs_py.kernels import b0_radps2


@dataclasses.dataclass(frozen=True)
class EsoNodeConfig:
    """What the ESO node needs (ROS parameters of node ``eso``)."""

    sample_rate_hz: float = sample_rate_param()
    eso: EsoConfig = param(EsoConfig(), doc='observer, eq. (15)')
    b0: B0Config = param(REQUIRED, doc='input gain b0 = a4 (scheduled or live), from the '
                         "run's design (required: no default)")
    unrecorded_topics: str = param('', doc=T.UNRECORDED_DOC)
    controllers: int = controllers_param()

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz)

    @property
    def reads_true_state(self) -> bool:
        """True when the node subscribes to ``hsv/true_state`` (live b0 reads its q̄)."""
        return self.b0.source == 'live'


class EsoOutput(NamedTuple):
    x1_hat_rad: float
    x2_hat_radps: float
    f_hat_radps2: float
    b0_radps2: float


class EsoCore:
    """Stateful observer step; call :meth:`on_sample` once per sample, in order."""

    def __init__(self, cfg: EsoNodeConfig) -> None:
        self.cfg = cfg
        self.sample_time_s = T.seconds(T.sample_time_ns(cfg.sample_rate_hz))
        self.gains = eso_gains(cfg.eso, self.sample_time_s)
        self.b0_table = compile_b0(cfg.b0)
        self.needs_flight_condition = cfg.reads_true_state
        self._state = None
        self._b0_prev = 0.0

    def on_sample(self, t_ns: int, pitch_rad: float, rate_radps: float, fin_applied_rad: float,
                  qbar_pa: float = 0.0) -> EsoOutput:
        """Estimate at t_k; ``qbar_pa`` (the true dynamic pressure) is read only for live b0.
        Raises ValueError (one line) on a non-finite input."""
        b0 = b0_radps2(self.b0_table, T.seconds(t_ns), float(qbar_pa))
        if self._state is None:
            self._state = eso_init(self.cfg.eso, pitch_rad, rate_radps)
        else:
            self._state = eso_update(self.cfg.eso, self.sample_time_s, self._state, pitch_rad,
                                     fin_applied_rad, self._b0_prev)
        self._b0_prev = b0
        s = self._state
        return EsoOutput(s.x1_hat_rad, s.x2_hat_radps, s.f_hat_radps2, b0)
