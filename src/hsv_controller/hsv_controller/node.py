"""Controller node: adaptive backstepping or ADRC, one command per sample (thin plumbing).

Inputs stamped t_k: ``hsv/reference``, ``hsv/measured``, ``hsv/eso/estimate``. Outputs stamped
t_k: ``hsv/fin_cmd`` (for [t_k, t_k+1]) and ``hsv/controller/internals``. Parameter ``law``
selects the law; both run through the same plumbing and :class:`ControllerCore`.
"""
from __future__ import annotations

import sys

from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import (HsvNode, ReadyGate, StampSync, declare_config, loop_qos,
                                 run_node)

from hsv_controller.core import ControllerCore, ControllerNodeConfig


class ControllerNode(HsvNode):
    def __init__(self) -> None:
        super().__init__('controller')
        self.core = ControllerCore(declare_config(self, ControllerNodeConfig))
        self.get_logger().info(f'law: {self.core.describe()}')
        self.fin_pub = self.create_publisher(JointState, T.FIN_CMD.name, loop_qos())
        self.internals_pub = self.create_publisher(JointState, T.INTERNALS.name, loop_qos())
        self.sync = StampSync(('reference', 'measured', 'estimate'), self.on_sample)
        subs = [
            self.create_subscription(JointTrajectory, T.REFERENCE.name,
                                     self.guard(self.on_reference), loop_qos(), raw=True),
            self.create_subscription(JointState, T.MEASURED.name,
                                     self.guard(self.on_measured), loop_qos(), raw=True),
            self.create_subscription(JointState, T.ESTIMATE.name,
                                     self.guard(self.on_estimate), loop_qos(), raw=True),
        ]
        self.gate = ReadyGate(self, [(self.fin_pub, len(T.FIN_CMD.subscribers)),
                                     (self.internals_pub, len(T.INTERNALS.subscribers))],
                              [(s, 1) for s in subs], role='controller')

    def on_reference(self, raw: bytes) -> None:
        t_ns, ref = T.reference_from_raw(raw)
        self.sync.put('reference', T.REFERENCE.name, t_ns, ref)

    def on_measured(self, raw: bytes) -> None:
        m = T.measured_from_raw(raw)
        self.sync.put('measured', T.MEASURED.name, m[0], m)

    def on_estimate(self, raw: bytes) -> None:
        t_ns, est = T.named_from_raw(T.ESTIMATE, raw, T.ESTIMATE_FIELDS)
        self.sync.put('estimate', T.ESTIMATE.name, t_ns, est)

    def on_sample(self, t_ns: int, ref: tuple, measured: tuple, est: tuple) -> None:
        _, pitch, rate, _fin, _fin_rate = measured
        out = self.core.on_sample(t_ns, *ref, pitch, rate, *est)
        self.fin_pub.publish(out.fin_cmd_raw)
        self.internals_pub.publish(out.internals_raw)

    def poll(self) -> None:
        self.gate.poll()


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(ControllerNode, args, 'controller'))


if __name__ == '__main__':
    main()
