"""ESO node: one observer step per sample, eq. (15), on the plant's measurement (thin plumbing).

Inputs stamped t_k: ``hsv/measured`` (pitch y_k and the fin applied over [t_k−1, t_k]) and,
when b0 comes from the live flight condition, ``hsv/true_state`` (its dynamic pressure).
Output stamped t_k: ``hsv/eso/estimate`` (:class:`~hsv_eso.core.EsoCore`).
"""
if __name__ == '__main__':                 # a Ctrl-C while starting exits quietly (code 0)
    from hsv_msgs_py import stop_signals
    stop_signals.defer()

import sys

from sensor_msgs.msg import JointState

from hsv_eso.core import EsoCore, EsoNodeConfig
from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import HsvNode, ReadyGate, StampSync, declare_config, loop_qos, run_node


class EsoNode(HsvNode):
    def __init__(self, cfg: EsoNodeConfig | None = None, **kwargs) -> None:
        super().__init__('eso', **kwargs)
        cfg = cfg if cfg is not None else declare_config(self, EsoNodeConfig)
        self.core = EsoCore(cfg)
        live = self.core.needs_flight_condition
        self.pub = self.create_publisher(JointState, T.ESTIMATE.name, loop_qos())
        self.sync = StampSync(['measured'] + (['true_state'] if live else []), self.on_sample)
        self.subs = [self.create_subscription(JointState, T.MEASURED.name,
                                              self.guard(self.on_measured), loop_qos(), raw=True)]
        if live:
            self.subs.append(self.create_subscription(
                JointState, T.TRUE_STATE.name, self.guard(self.on_true_state), loop_qos(),
                raw=True))
        self.gate = ReadyGate(self, [(self.pub, T.expected_subscribers(
                                  T.ESTIMATE, cfg.unrecorded_topics,
                                  controllers=cfg.controllers))],
                              [(s, 1) for s in self.subs], role='eso')

    def on_measured(self, raw: bytes) -> None:
        m = T.measured_from_raw(raw)
        self.sync.put('measured', T.MEASURED.name, m[0], m)

    def on_true_state(self, raw: bytes) -> None:
        t_ns, (qbar,) = T.named_from_raw(T.TRUE_STATE, raw, ('dynamic_pressure_pa',))
        self.sync.put('true_state', T.TRUE_STATE.name, t_ns, qbar)

    def on_sample(self, t_ns: int, measured: tuple, qbar_pa: float = 0.0) -> None:
        _, pitch, rate, fin, _fin_rate = measured
        e = self.core.on_sample(t_ns, pitch, rate, fin, qbar_pa)
        self.pub.publish(T.ESTIMATE_CODEC.encode(t_ns, e))

    def poll(self) -> None:
        self.gate.poll()


def main(args: list[str] | None = None) -> int:
    return run_node(EsoNode, args, 'eso')


if __name__ == '__main__':
    sys.exit(main())
