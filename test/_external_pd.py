"""A black-box controller node for ``campaign.sh --external`` (test only): plain rclpy and
standard messages, nothing imported from the project (the node of docs/own-controller.md).

PD on the tracking error with the ESO's disturbance compensation, δ = (kp e + kd ė − f̂)/b0.
Misbehaviours, to test that a campaign marks the run failed and leaves nothing behind:

* ``--crash-at-step N``: raises at step N (the process exits with a traceback, code 1);
* ``--hang-at-step N``: stops answering at step N, ignoring SIGINT and SIGTERM, with a child
  process that ignores them too (only SIGKILL of the process group ends them);
* ``--never-ready``: creates every endpoint but never announces itself on ``hsv/run/ready``;
* ``--step-delay-s S``: sleeps S wall seconds before each command (a slow but live node).

``--pid-file PATH`` appends this process's pid (and its child's) to PATH, one a line.
"""
import argparse
import os
import signal
import subprocess
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

LOOP = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=16,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
KP_PS2, KD_PS = 60.0, 12.0             # closed loop s^2 + KD s + KP
SAMPLE_TIME_NS = 10_000_000           # 100 Hz


class ExternalPd:
    def __init__(self, args):
        self.args = args
        self.node = n = rclpy.create_node('external_pd')
        self.pending = {}
        self.end = None
        self.fin_pub = n.create_publisher(JointState, 'hsv/fin_cmd', LOOP)
        self.ready_pub = n.create_publisher(String, 'hsv/run/ready', LATCHED)
        self.subs = [n.create_subscription(JointTrajectory, 'hsv/reference',
                                           lambda m: self.put('ref', m), LOOP),
                     n.create_subscription(JointState, 'hsv/measured',
                                           lambda m: self.put('meas', m), LOOP),
                     n.create_subscription(JointState, 'hsv/eso/estimate',
                                           lambda m: self.put('est', m), LOOP)]
        n.create_subscription(String, 'hsv/run/end', self.on_end, LATCHED)

    def matched(self):
        return (self.fin_pub.get_subscription_count() >= 2
                and all(s.get_publisher_count() >= 1 for s in self.subs))

    def put(self, name, msg):
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        slot = self.pending.setdefault(key, {})
        slot[name] = msg
        if len(slot) == 3:
            del self.pending[key]
            self.step(slot['ref'], slot['meas'], slot['est'])

    def step(self, ref, meas, est):
        stamp = meas.header.stamp
        k = (stamp.sec * 1_000_000_000 + stamp.nanosec) // SAMPLE_TIME_NS
        if k == self.args.crash_at_step:
            raise RuntimeError(f'simulated crash at step {k}')
        if k == self.args.hang_at_step:
            hang(self.args.pid_file)
        if self.args.step_delay_s:
            time.sleep(self.args.step_delay_s)
        p = ref.points[0]
        e = p.positions[0] - meas.position[0]
        e_dot = p.velocities[0] - meas.velocity[0]
        x = dict(zip(est.name, est.position))
        fin = (KP_PS2 * e + KD_PS * e_dot - x['f_hat_radps2']) / x['b0_radps2']
        out = JointState(name=['elevator'], position=[fin])
        out.header.stamp = stamp
        self.fin_pub.publish(out)

    def on_end(self, msg):
        self.end = msg.data


def hang(pid_file):
    """Stop answering for good: SIGINT and SIGTERM ignored, here and in a child."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    child = subprocess.Popen([sys.executable, '-c', 'import signal, time\n'
                              'for s in (signal.SIGINT, signal.SIGTERM):\n'
                              '    signal.signal(s, signal.SIG_IGN)\n'
                              'time.sleep(3600)'])
    if pid_file:
        with open(pid_file, 'a') as f:
            f.write(f'{child.pid}\n')
    print('hanging', flush=True)
    while True:
        time.sleep(3600)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--crash-at-step', type=int, default=-1)
    ap.add_argument('--hang-at-step', type=int, default=-1)
    ap.add_argument('--never-ready', action='store_true')
    ap.add_argument('--step-delay-s', type=float, default=0.0)
    ap.add_argument('--pid-file', default='')
    args, ros_args = ap.parse_known_args()
    if args.pid_file:
        with open(args.pid_file, 'a') as f:
            f.write(f'{os.getpid()}\n')
    rclpy.init(args=[sys.argv[0], *ros_args])
    c = ExternalPd(args)
    announced = False
    try:
        while rclpy.ok() and c.end is None:
            rclpy.spin_once(c.node, timeout_sec=0.05)     # wall-clock polling
            if not announced and not args.never_ready and c.matched():
                c.ready_pub.publish(String(data='controller'))
                announced = True
            elif announced and c.subs[1].get_publisher_count() == 0:
                c.end = 'stopped: hsv/measured has no publisher any more'
    except KeyboardInterrupt:
        pass
    print(f'run ended: {c.end}', flush=True)
    c.node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
