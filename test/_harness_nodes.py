"""Throwaway processes for test_harness.py, run as ``python -m _harness_nodes <role> ...``.

Roles:
  talker <topic> <period_s>  a properly written Jazzy node publishing std_msgs/String
                             ``hello <n>``; prints ``talker ready`` once its publisher exists
                             and exits 0 on SIGINT or SIGTERM.
  stubborn                   ignores SIGINT and SIGTERM, starts a ``sleep`` child (which
                             inherits the ignored signals) and prints ``stubborn ready
                             child=<pid>``; only SIGKILL of the process group stops both.
  chatty <n_lines> <exit_code>
                             prints ``line <i>`` n_lines times, then exits with exit_code
                             (a negative exit_code: sleeps instead, until killed).
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time


def talker(topic: str, period_s: float) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from std_msgs.msg import String

    class Talker(Node):
        def __init__(self) -> None:
            super().__init__('harness_talker')
            self._count = 0
            self._pub = self.create_publisher(String, topic, 10)
            self.create_timer(period_s, self._tick)

        def _tick(self) -> None:
            self._pub.publish(String(data=f'hello {self._count}'))
            self._count += 1

    rclpy.init()
    node = Talker()
    print('talker ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def stubborn() -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    child = subprocess.Popen(['sleep', '600'])  # SIG_IGN survives exec
    print(f'stubborn ready child={child.pid}', flush=True)
    while True:
        time.sleep(1.0)


def chatty(n_lines: int, exit_code: int) -> int:
    for i in range(n_lines):
        print(f'line {i}', flush=True)
    if exit_code < 0:
        time.sleep(600.0)
    return exit_code


if __name__ == '__main__':
    role, args = sys.argv[1], sys.argv[2:]
    if role == 'talker':
        sys.exit(talker(args[0], float(args[1])))
    elif role == 'stubborn':
        sys.exit(stubborn())
    elif role == 'chatty':
        sys.exit(chatty(int(args[0]), int(args[1])))
    sys.exit(f'unknown role {role!r}')
