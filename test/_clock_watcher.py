"""A node reading its ROS clock (use_sim_time) as fast as it can, for the --clock-rate test.

Polls ``get_clock().now()`` on a steady 1 ms wall timer (a sim-time timer would never fire
before the first /clock) and, when the latched ``hsv/run/end`` arrives, prints the distinct
times it saw: ``clock: N values, steps [ns]: s1 s2 ...`` and exits 0.
"""
import sys

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from hsv_msgs_py import topics as T


class ClockWatcher(Node):
    def __init__(self) -> None:
        super().__init__('clock_watcher',
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.seen: list[int] = []
        self.done = False
        self.create_timer(0.001, self.poll, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_subscription(String, T.RUN_END.name, self.on_end,
                                 T.qos_profile(T.RUN_END.qos))
        print('watching', flush=True)

    def poll(self) -> None:
        now = self.get_clock().now().nanoseconds
        if now and (not self.seen or now != self.seen[-1]):
            self.seen.append(now)

    def on_end(self, _msg: String) -> None:
        steps = sorted({b - a for a, b in zip(self.seen, self.seen[1:])})
        print(f'clock: {len(self.seen)} values, first {self.seen[:1]}, steps [ns]: '
              + ' '.join(str(s) for s in steps), flush=True)
        self.done = True


def main() -> int:
    rclpy.init()
    node = ClockWatcher()
    try:
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        # No destroy_node(): with the steady-clock timer, destroying the /rosout publisher
        # blocks in this rclpy (destroy_when_not_in_use); the process ends here anyway.
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
