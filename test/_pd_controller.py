"""A user's own controller for ``--controller none``, written as the README tells (test only).

PD on the tracking error with the ESO's disturbance compensation, δ = (kp e + kd ė − f̂)/b0.
``--nan-at-step N`` publishes NaN at step N (to test the loop's non-finite-value guard).
"""
import argparse
import math
import sys

from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import HsvNode, ReadyGate, StampSync, loop_qos, run_node

KP_PS2, KD_PS = 60.0, 12.0


class PdController(HsvNode):
    def __init__(self, nan_at_step: int) -> None:
        super().__init__('my_controller')
        self.nan_at_step = nan_at_step
        self.pub = self.create_publisher(JointState, T.FIN_CMD.name, loop_qos())
        self.sync = StampSync(('reference', 'measured', 'estimate'), self.on_sample)
        subs = [
            self.create_subscription(JointTrajectory, T.REFERENCE.name,
                                     self.guard(self.on_reference), loop_qos(), raw=True),
            self.create_subscription(JointState, T.MEASURED.name,
                                     self.guard(self.on_measured), loop_qos(), raw=True),
            self.create_subscription(JointState, T.ESTIMATE.name,
                                     self.guard(self.on_estimate), loop_qos(), raw=True),
        ]
        self.gate = ReadyGate(self, [(self.pub, len(T.FIN_CMD.subscribers))],
                              [(s, 1) for s in subs], role='controller')
        self.period_ns = T.sample_time_ns(100.0)

    def on_reference(self, raw):
        self.sync.put('reference', T.REFERENCE.name, *T.reference_from_raw(raw))

    def on_measured(self, raw):
        m = T.measured_from_raw(raw)
        self.sync.put('measured', T.MEASURED.name, m[0], m)

    def on_estimate(self, raw):
        self.sync.put('estimate', T.ESTIMATE.name,
                      *T.named_from_raw(T.ESTIMATE, raw, T.ESTIMATE_FIELDS))

    def on_sample(self, t_ns, ref, measured, est):
        phi_r, phi_r_dot, _ = ref
        _, phi, rate, _, _ = measured
        _x1, _x2, f_hat, b0 = est
        fin = (KP_PS2 * (phi_r - phi) + KD_PS * (phi_r_dot - rate) - f_hat) / b0
        if t_ns // self.period_ns == self.nan_at_step:
            fin = math.nan
        self.pub.publish(T.FIN_CMD_CODEC.encode(t_ns, (fin,)))

    def poll(self):
        self.gate.poll()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--nan-at-step', type=int, default=-1)
    args, ros_args = ap.parse_known_args()
    sys.exit(run_node(lambda: PdController(args.nan_at_step), [sys.argv[0], *ros_args], 'my_controller'))


if __name__ == '__main__':
    main()
