"""Plant simulator node: owns /clock and steps the vehicle in lock-step (thin plumbing).

Start-up: waits until its own endpoints are matched and every role in ``wait_for_roles`` has
announced itself on ``hsv/run/ready``, then publishes sample 0. For each ``hsv/fin_cmd``
stamped with the current t_k it integrates to t_k+1 (:class:`~hsv_plant.core.PlantCore`) and
publishes the next sample: ``hsv/measured``, ``hsv/true_state``, then ``/clock`` (every
``clock_every`` samples). With ``real_time_factor`` > 0 it waits on the wall clock until the
sample is due (1.0 = real time); the rest of the loop is paced by it. After the final sample it
idles until shut down. There is no loop timer.
"""
if __name__ == '__main__':                 # a Ctrl-C while starting exits quietly (code 0)
    from hsv_msgs_py import stop_signals
    stop_signals.defer()

import sys
import time

from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hsv_msgs_py import topics as T
from hsv_msgs_py.rosnode import (
    EXIT_LOOP,
    EXIT_WATCHDOG,
    HsvNode,
    ReadyGate,
    declare_config,
    loop_qos,
    run_node,
)
from hsv_plant.core import PlantCore, PlantNodeConfig

_TRUE_STATE = T.TRUE_STATE_FIELDS


class PlantNode(HsvNode):
    def __init__(self, cfg: PlantNodeConfig | None = None, **kwargs) -> None:
        super().__init__('plant', **kwargs)
        cfg = cfg if cfg is not None else declare_config(self, PlantNodeConfig)
        self.core = PlantCore(cfg)
        self.clock_every = cfg.clock_every
        self.pace_s = 1.0 / cfg.real_time_factor if cfg.real_time_factor > 0 else 0.0
        self.clock_pub = self.create_publisher(Clock, T.CLOCK.name, T.qos_profile(T.QOS_CLOCK))
        self.true_pub = self.create_publisher(JointState, T.TRUE_STATE.name, loop_qos())
        self.meas_pub = self.create_publisher(JointState, T.MEASURED.name, loop_qos())
        self.fin_sub = self.create_subscription(JointState, T.FIN_CMD.name,
                                                self.guard(self.on_fin_cmd), loop_qos(),
                                                raw=True)
        self.ready_sub = self.create_subscription(String, T.READY.name, self.on_ready,
                                                  T.qos_profile(T.READY.qos))
        off = cfg.unrecorded_topics
        true_subs = T.expected_subscribers(     # recorder (+ the ESO for a live b0)
            T.TRUE_STATE, off, cfg.true_state_subscribers)
        self.gate = ReadyGate(self, [(self.clock_pub, T.expected_subscribers(T.CLOCK, off, 1)),
                                     (self.true_pub, true_subs),
                                     (self.meas_pub, T.expected_subscribers(
                                         T.MEASURED, off, cfg.measured_subscribers))],
                              [(self.fin_sub, 1)], role='plant')
        self.waiting = {r.strip() for r in cfg.wait_for_roles.split(',') if r.strip()}
        self.timeout_s = cfg.startup_timeout_s
        self.started_wall = time.monotonic()
        self.next_report = self.started_wall + 5.0
        self.running = False
        self.wall0 = 0.0

    def on_ready(self, msg: String) -> None:
        self.waiting.discard(msg.data)

    def poll(self) -> None:
        if self.running:
            return
        self.gate.poll()
        if self.gate.ready and not self.waiting:
            self.running = True
            self.get_logger().info('all nodes ready: starting at t = 0')
            self.wall0 = time.monotonic()
            self.publish_sample()
        elif time.monotonic() > self.next_report:
            self.next_report = time.monotonic() + 5.0
            self.get_logger().info('waiting for: ' + '; '.join(
                self.gate.missing() + [f'ready from {r}' for r in sorted(self.waiting)]))
        if not self.running and time.monotonic() - self.started_wall > self.timeout_s:
            missing = self.gate.missing() + [f'no ready from {r}' for r in sorted(self.waiting)]
            self.fail(f'start-up timed out after {self.timeout_s:g} s: ' + '; '.join(missing),
                      EXIT_WATCHDOG)

    def publish_sample(self) -> None:
        s = self.core.outputs()
        t_ns = self.core.t_ns
        if self.pace_s:                  # real-time pacing: only the plant waits
            delay = self.wall0 + T.seconds(t_ns) * self.pace_s - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
        self.meas_pub.publish(T.MEASURED_CODEC.encode(
            t_ns, (s.pitch_measured_rad, s.fin_applied_rad),
            (s.pitch_rate_measured_radps, s.fin_rate_radps)))
        self.true_pub.publish(T.TRUE_STATE_CODEC.encode(
            t_ns, tuple(getattr(s, f) for f in _TRUE_STATE)))
        if s.k % self.clock_every == 0:
            self.clock_pub.publish(T.CLOCK_CODEC.encode(t_ns))
        for warning in self.core.new_warnings():
            self.get_logger().warning(warning)
        if self.core.done:
            self.get_logger().info(f'final sample published (t = {T.seconds(t_ns):g} s)')

    def on_fin_cmd(self, raw: bytes) -> None:
        t_ns, fin = T.fin_cmd_from_raw(raw)
        if not self.running or t_ns != self.core.t_ns:
            self.fail(f'{T.FIN_CMD.name} stamped t = {T.seconds(t_ns):.6f} s while the plant is '
                      f'at t = {T.seconds(self.core.t_ns):.6f} s (step {self.core.k})', EXIT_LOOP)
            return
        if self.core.done:
            return
        self.core.apply(fin)
        self.publish_sample()


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args, 'plant')


if __name__ == '__main__':
    sys.exit(main())
