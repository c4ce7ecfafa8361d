"""A user's own controller for ``--controller none``, written as the README tells (test only).

PD on the tracking error with the ESO's disturbance compensation, δ = (kp e + kd ė − f̂)/b0,
on the public helpers a user imports: ``LoopInputs`` pairs the three inputs by stamp,
``ReadyGate`` announces the role once its endpoints are matched, and the node exits by itself
when the latched ``hsv/run/end`` arrives. ``--nan-at-step N`` publishes NaN at step N (to test
the loop's non-finite-value guard).
"""
import argparse
import math
import sys

from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import HsvNode, LoopInputs, ReadyGate, loop_qos, run_node

KP_PS2, KD_PS = 60.0, 12.0


class PdController(HsvNode):
    def __init__(self, nan_at_step: int) -> None:
        super().__init__('my_controller')
        self.nan_at_step = nan_at_step
        self.pub = self.create_publisher(JointState, T.FIN_CMD.name, loop_qos())
        self.inputs = LoopInputs(self, self.on_sample)
        self.create_subscription(String, T.RUN_END.name, self.on_end,
                                 T.qos_profile(T.RUN_END.qos))
        self.gate = ReadyGate(self, [(self.pub, len(T.FIN_CMD.subscribers))],
                              [(s, 1) for s in self.inputs.subscriptions], role='controller')
        self.period_ns = T.sample_time_ns(100.0)

    def on_sample(self, t_ns, ref, measured, est):
        phi_r, phi_r_dot, _ = ref
        _, phi, rate, _, _ = measured
        _x1, _x2, f_hat, b0 = est
        fin = (KP_PS2 * (phi_r - phi) + KD_PS * (phi_r_dot - rate) - f_hat) / b0
        if t_ns // self.period_ns == self.nan_at_step:
            fin = math.nan
        self.pub.publish(T.FIN_CMD_CODEC.encode(t_ns, (fin,)))

    def on_end(self, msg):
        print(f'run ended: {msg.data}', flush=True)
        self.finish()

    def poll(self):
        self.gate.poll()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--nan-at-step', type=int, default=-1)
    args, ros_args = ap.parse_known_args()
    sys.exit(run_node(lambda: PdController(args.nan_at_step), [sys.argv[0], *ros_args],
                      'my_controller'))


if __name__ == '__main__':
    main()
