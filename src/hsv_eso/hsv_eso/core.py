"""The observer step both the ROS ESO node and the offline runner call (ROS-free).

At sample k the core receives the measured pitch y_k and the fin that was applied over
[t_k−1, t_k] (both from the plant's ``hsv/measured``), runs one step of the discrete ESO of
eq. (15) with the input gain b0 of that interval, and returns x̂1, x̂2, f̂ at t_k together with
b0(t_k), the input gain for the next interval (the controllers use the same value as a4).
At k = 0 it only initialises (:func:`hsv_eso.eso.eso_init`).
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, validate
from hsv_plant.schedule import B0Schedule

from hsv_eso.eso import EsoConfig, eso_gains, eso_init, eso_step


@dataclasses.dataclass(frozen=True)
class EsoNodeConfig:
    """What the ESO node needs (ROS parameters of node ``eso``)."""

    sample_rate_hz: float = param(100.0, unit='Hz', doc='loop sample rate', lo=1.0, hi=1e4)
    eso: EsoConfig = param(EsoConfig(), doc='observer, eq. (15)')
    b0: B0Schedule = param(B0Schedule(), doc='input gain b0 = a4 (scheduled or live)')

    def __post_init__(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz)


class EsoOutput(NamedTuple):
    x1_hat_rad: float
    x2_hat_radps: float
    f_hat_radps2: float
    b0_radps2: float
    raw: bytes


class EsoCore:
    """Stateful observer step; call :meth:`on_sample` once per sample, in order."""

    def __init__(self, cfg: EsoNodeConfig) -> None:
        self.cfg = cfg
        self.gains = eso_gains(cfg.eso, T.seconds(T.sample_time_ns(cfg.sample_rate_hz)))
        self.needs_flight_condition = cfg.b0.source == 'live'
        self._state = None
        self._b0_prev = 0.0

    def on_sample(self, t_ns: int, pitch_rad: float, rate_radps: float, fin_applied_rad: float,
                  speed_mps: float = 0.0, altitude_m: float = 0.0) -> EsoOutput:
        b0 = self.cfg.b0.b0(T.seconds(t_ns), speed_mps, altitude_m)
        if self._state is None:
            self._state = eso_init(self.cfg.eso, pitch_rad, rate_radps)
        else:
            self._state = eso_step(self.gains, self._state, pitch_rad, fin_applied_rad,
                                   self._b0_prev)
        self._b0_prev = b0
        s = self._state
        values = (s.x1_hat_rad, s.x2_hat_radps, s.f_hat_radps2, b0)
        return EsoOutput(*values, T.ESTIMATE_CODEC.encode(t_ns, values))
