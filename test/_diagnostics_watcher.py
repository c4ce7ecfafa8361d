"""A monitor of ``/diagnostics``, as rqt_robot_monitor would be, for test_diagnostics.py.

Prints ``watching`` once up, then each status it receives as one JSON line ``{"level": int,
"name": ..., "message": ..., "hardware_id": ..., "values": {key: value}, "stamp_ns": int}``,
and exits 0 when the latched ``hsv/run/end`` arrives.
"""
import json
import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import String

from hsv_msgs_py import topics as T


class DiagnosticsWatcher(Node):
    def __init__(self) -> None:
        super().__init__('diagnostics_watcher')
        self.done = False
        self.create_subscription(DiagnosticArray, T.DIAGNOSTICS.name, self.on_status,
                                 T.qos_profile(T.DIAGNOSTICS.qos))
        self.create_subscription(String, T.RUN_END.name, self.on_end,
                                 T.qos_profile(T.RUN_END.qos))
        print('watching', flush=True)

    def on_status(self, msg: DiagnosticArray) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        for s in msg.status:
            print(json.dumps({'level': s.level[0], 'name': s.name, 'message': s.message,
                              'hardware_id': s.hardware_id, 'stamp_ns': stamp,
                              'values': {kv.key: kv.value for kv in s.values}}), flush=True)

    def on_end(self, _msg: String) -> None:
        self.done = True


def main() -> int:
    rclpy.init()
    node = DiagnosticsWatcher()
    try:
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
