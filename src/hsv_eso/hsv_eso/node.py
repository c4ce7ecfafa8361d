"""ESO node: one observer step per sample, eq. (15), on the plant's measurement (thin plumbing).

Inputs stamped t_k: ``hsv/measured`` (pitch y_k and the fin applied over [t_k−1, t_k]) and,
when b0 is computed from the live flight condition, ``hsv/true_state`` (speed, altitude).
Output stamped t_k: ``hsv/eso/estimate``.
"""
from __future__ import annotations

import sys

from sensor_msgs.msg import JointState

from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import (HsvNode, ReadyGate, StampSync, declare_config, loop_qos,
                                 run_node)

from hsv_eso.core import EsoCore, EsoNodeConfig


class EsoNode(HsvNode):
    def __init__(self) -> None:
        super().__init__('eso')
        self.core = EsoCore(declare_config(self, EsoNodeConfig))
        self.pub = self.create_publisher(JointState, T.ESTIMATE.name, loop_qos())
        inputs = ['measured'] + (['true_state'] if self.core.needs_flight_condition else [])
        self.sync = StampSync(inputs, self.on_sample)
        self.subs = [self.create_subscription(JointState, T.MEASURED.name,
                                              self.guard(self.on_measured), loop_qos(), raw=True)]
        if self.core.needs_flight_condition:
            self.subs.append(self.create_subscription(
                JointState, T.TRUE_STATE.name, self.guard(self.on_true_state), loop_qos(),
                raw=True))
        self.gate = ReadyGate(self, [(self.pub, len(T.ESTIMATE.subscribers))],
                              [(s, 1) for s in self.subs], role='eso')

    def on_measured(self, raw: bytes) -> None:
        m = T.measured_from_raw(raw)
        self.sync.put('measured', T.MEASURED.name, m[0], m)

    def on_true_state(self, raw: bytes) -> None:
        t_ns, flight = T.named_from_raw(T.TRUE_STATE, raw, ('speed_mps', 'altitude_m'))
        self.sync.put('true_state', T.TRUE_STATE.name, t_ns, flight)

    def on_sample(self, t_ns: int, measured: tuple, flight: tuple = (0.0, 0.0)) -> None:
        _, pitch, rate, fin, _fin_rate = measured
        self.pub.publish(self.core.on_sample(t_ns, pitch, rate, fin, *flight).raw)

    def poll(self) -> None:
        self.gate.poll()


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(EsoNode, args, 'eso'))


if __name__ == '__main__':
    main()
