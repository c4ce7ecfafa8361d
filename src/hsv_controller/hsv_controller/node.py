"""Controller node: adaptive backstepping or ADRC, one command per sample (thin plumbing).

Inputs stamped t_k: ``hsv/reference``, ``hsv/measured``, ``hsv/eso/estimate``, paired by
:class:`~hsv_msgs_py.rosnode.LoopInputs` (the helper a user's own controller imports too).
Outputs stamped t_k: ``hsv/fin_cmd`` (for [t_k, t_k+1]) and ``hsv/controller/internals``.
Parameter ``law`` selects the law; both run through :class:`~hsv_controller.core.ControllerCore`.
"""
if __name__ == '__main__':                 # a Ctrl-C while starting exits quietly (code 0)
    from hsv_msgs_py import stop_signals
    stop_signals.defer()

import sys

from sensor_msgs.msg import JointState

from hsv_controller.core import ControllerCore, ControllerNodeConfig
from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import HsvNode, LoopInputs, ReadyGate, declare_config, loop_qos, run_node


class ControllerNode(HsvNode):
    def __init__(self, cfg: ControllerNodeConfig | None = None, **kwargs) -> None:
        super().__init__('controller', **kwargs)
        cfg = cfg if cfg is not None else declare_config(self, ControllerNodeConfig)
        self.core = ControllerCore(cfg)
        self.get_logger().info(f'law: {self.core.describe()}')
        self.internals_codec = T.internals_codec(self.core.fields)
        self.fin_pub = self.create_publisher(JointState, T.FIN_CMD.name, loop_qos())
        self.internals_pub = self.create_publisher(JointState, T.INTERNALS.name, loop_qos())
        self.inputs = LoopInputs(self, self.on_sample)
        off = cfg.unrecorded_topics
        self.gate = ReadyGate(self, [(self.fin_pub, T.expected_subscribers(T.FIN_CMD, off)),
                                     (self.internals_pub,
                                      T.expected_subscribers(T.INTERNALS, off))],
                              [(s, 1) for s in self.inputs.subscriptions], role='controller')

    def on_sample(self, t_ns: int, ref: tuple, measured: tuple, est: tuple) -> None:
        _, pitch, rate, _fin, _fin_rate = measured
        out = self.core.on_sample(t_ns, *ref, pitch, rate, *est)
        self.fin_pub.publish(T.FIN_CMD_CODEC.encode(t_ns, (out.fin_cmd_rad,)))
        self.internals_pub.publish(self.internals_codec.encode(t_ns, out.internals))

    def poll(self) -> None:
        self.gate.poll()


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args, 'controller')


if __name__ == '__main__':
    sys.exit(main())
