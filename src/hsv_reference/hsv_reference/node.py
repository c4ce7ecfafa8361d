"""Reference node: publishes φ_r, φ̇_r, φ̈_r for every sample (thin plumbing).

The reference is a function of time alone, so it is kept off the loop's critical path: when the
plant's measurement of sample k arrives, the node publishes the reference of sample k+1 (and, at
k = 0, of sample 0 first). The controller pairs messages by stamp, so it simply holds the next
reference until the sample's measurement and estimate arrive. (It is triggered by the
measurement rather than by ``/clock`` because the measurement's readers are counted exactly at
start-up, so no first sample can be lost to a half-matched connection, and ``/clock`` may tick
only every few samples.)
"""
if __name__ == '__main__':                 # a Ctrl-C while starting exits quietly (code 0)
    from hsv_msgs_py import stop_signals
    stop_signals.defer()

import sys

from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import HsvNode, ReadyGate, declare_config, loop_qos, run_node
from hsv_reference.core import ReferenceCore, ReferenceNodeConfig


class ReferenceNode(HsvNode):
    def __init__(self, cfg: ReferenceNodeConfig | None = None, **kwargs) -> None:
        super().__init__('reference', **kwargs)
        cfg = cfg if cfg is not None else declare_config(self, ReferenceNodeConfig)
        self.core = ReferenceCore(cfg)
        self.get_logger().info(f'profile: {self.core.profile!r}')
        self.pub = self.create_publisher(JointTrajectory, T.REFERENCE.name, loop_qos())
        self.sub = self.create_subscription(JointState, T.MEASURED.name,
                                            self.guard(self.on_measured), loop_qos(), raw=True)
        self.gate = ReadyGate(self, [(self.pub, T.expected_subscribers(
                                  T.REFERENCE, cfg.unrecorded_topics,
                                  controllers=cfg.controllers))], [(self.sub, 1)],
                              role='reference')

    def publish(self, t_ns: int) -> None:
        self.pub.publish(T.REFERENCE_CODEC.encode(t_ns, *self.core.on_sample(t_ns)))

    def on_measured(self, raw: bytes) -> None:
        t_ns = T.measured_from_raw(raw)[0]
        if t_ns == 0:
            self.publish(0)
        if t_ns < self.core.final_ns:
            self.publish(t_ns + self.core.period_ns)

    def poll(self) -> None:
        self.gate.poll()


def main(args: list[str] | None = None) -> int:
    return run_node(ReferenceNode, args, 'reference')


if __name__ == '__main__':
    sys.exit(main())
