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
  stopper <ending>           an HsvNode under hsv_msgs_py.rosnode.run_node that ends at once:
                             ``finish`` (its job done), ``fail`` (NodeFailure 'boom', code 3),
                             ``close-raises`` (its close raises), ``teardown-stalls`` (its
                             destroy_node sleeps 30 s in C holding the GIL, as Fast DDS once
                             stalled there), ``fail-teardown-stalls`` (both of the last two
                             that apply: fails, then stalls).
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


def stopper(ending: str) -> int:
    import ctypes

    from hsv_msgs_py.rosnode import HsvNode, run_node

    class Stopper(HsvNode):
        def __init__(self) -> None:
            super().__init__('stopper')
            if ending.startswith('fail'):
                self.fail('boom', 3)
            else:
                self.finish()

        def close(self) -> None:
            if ending == 'close-raises':
                raise RuntimeError('close broke')

        def destroy_node(self) -> None:
            if ending.endswith('teardown-stalls'):
                ctypes.PyDLL('libc.so.6').sleep(30)   # a C call that keeps the GIL
            super().destroy_node()

    return run_node(Stopper, [sys.argv[0]], 'stopper')


if __name__ == '__main__':
    role, args = sys.argv[1], sys.argv[2:]
    if role == 'talker':
        sys.exit(talker(args[0], float(args[1])))
    elif role == 'stubborn':
        sys.exit(stubborn())
    elif role == 'chatty':
        sys.exit(chatty(int(args[0]), int(args[1])))
    elif role == 'stopper':
        sys.exit(stopper(args[0]))
    sys.exit(f'unknown role {role!r}')
