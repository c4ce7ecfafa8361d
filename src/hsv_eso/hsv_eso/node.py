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
                                              self.guard(self.on_measured), loop_qos())]
        if self.core.needs_flight_condition:
            self.subs.append(self.create_subscription(
                JointState, T.TRUE_STATE.name, self.guard(self.on_true_state), loop_qos()))
        self.gate = ReadyGate(self, [(self.pub, len(T.ESTIMATE.subscribers))],
                              [(s, 1) for s in self.subs], role='eso')

    def on_measured(self, msg: JointState) -> None:
        self.sync.put('measured', T.MEASURED.name, msg)

    def on_true_state(self, msg: JointState) -> None:
        self.sync.put('true_state', T.TRUE_STATE.name, msg)

    def on_sample(self, t_ns: int, measured: JointState, true_state: JointState | None = None
                  ) -> None:
        speed = altitude = 0.0
        if true_state is not None:
            flight = T.named_values(T.TRUE_STATE, true_state, ('speed_mps', 'altitude_m'))
            speed, altitude = flight['speed_mps'], flight['altitude_m']
        out = self.core.on_sample(
            t_ns, T.joint_value(T.MEASURED, measured, T.PITCH_JOINT),
            T.joint_value(T.MEASURED, measured, T.PITCH_JOINT, 'velocity'),
            T.joint_value(T.MEASURED, measured, T.FIN_JOINT), speed, altitude)
        self.pub.publish(out.raw)

    def poll(self) -> None:
        self.gate.poll()


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(EsoNode, args))


if __name__ == '__main__':
    main()
