#!/usr/bin/env python3
"""Round-trip latency of a minimal publish -> reply between two ROS 2 processes.

A ping process publishes std_msgs/Header on /bench/ping and times the echo process's copy on
/bench/pong, both with the loop topics' QoS of the contract (RELIABLE, KEEP_ALL, VOLATILE). The
first ping goes out once the ping side sees both directions matched, and is repeated until
answered (the echo's side may match later); each next one is published from the callback that
receives the reply. Both processes use the same executor: ``events``
(rclpy.experimental.EventsExecutor) or ``single`` (the default SingleThreadedExecutor). With
``raw=True`` the echo subscribes with ``raw=True`` and republishes the received CDR bytes
unchanged.

Usage:  python scripts/bench_rtt.py [-n 2000] [--warmup 200]     (prints numbers, no asserts)

From another script (this file is not in a package; put its directory on sys.path):

    sys.path.insert(0, str(repo_root / 'scripts'))
    from bench_rtt import measure_rtt_us
    stats = measure_rtt_us(2000, executor='events')   # {'median_us': ..., 'p90_us': ..., ...}

Each measurement reserves its own ROS domain (hsv_bringup.rosenv.allocate_domain_id) and runs
both processes with hsv_bringup.rosenv.ros_environment, i.e. on loopback/shared memory only.
The calling process never imports rclpy.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
try:
    from hsv_bringup import rosenv
except ImportError:  # source tree, package not installed
    sys.path.insert(0, str(REPO_ROOT / 'src' / 'hsv_bringup'))
    from hsv_bringup import rosenv

EXECUTORS = ('events', 'single')
PING_TOPIC = '/bench/ping'
PONG_TOPIC = '/bench/pong'
MATCH_TIMEOUT_S = 15.0  # discovery of the other process, both directions
REPLY_TIMEOUT_S = 5.0  # one missing reply means the run is broken
STOP_TIMEOUT_S = 5.0  # echo: SIGINT, then this long before SIGKILL
HANDSHAKE_PERIOD_S = 0.05  # ping: repeat the first ping until it is answered
SPIN_TIMEOUT_S = 1.0  # echo: spin_once wake-up; any finite value avoids the livelock
RESULT_PREFIX = 'RESULT '


# -- the two ROS processes ------------------------------------------------------------------

def _loop_qos() -> Any:
    """The loop topics' QoS of the contract (hsv_msgs_py.topics: reliable, keep all, volatile)."""
    from hsv_msgs_py.topics import QOS_LOOP, qos_profile

    return qos_profile(QOS_LOOP)


def _make_executor(kind: str, context: Any) -> Any:
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def run_echo(executor_kind: str, raw: bool) -> int:
    """Republish every /bench/ping sample on /bench/pong until SIGINT/SIGTERM."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Header

    rclpy.init()
    node = rclpy.create_node('bench_echo')
    pub = node.create_publisher(Header, PONG_TOPIC, _loop_qos())
    # raw=True hands over the CDR bytes; publish() accepts bytes and sends them unchanged.
    node.create_subscription(Header, PING_TOPIC, pub.publish, _loop_qos(), raw=raw)
    executor = _make_executor(executor_kind, node.context)
    executor.add_node(node)
    print('echo ready', flush=True)
    try:
        # Not executor.spin(): EventsExecutor.spin() (and spin_until_future_complete without a
        # timeout) livelocks in this rclpy build and blocks every delivery to this process.
        while rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _process_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of process ``pid``, all threads (Linux /proc), else None."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, ValueError, IndexError):
        return None


def run_ping(executor_kind: str, n: int, warmup: int, echo_pid: int | None = None) -> int:
    """Time ``warmup + n`` round trips; print the last ``n`` (µs) as one JSON line.

    Also the CPU time both processes spent over the ``n`` timed round trips (every thread:
    executor, middleware receive and event threads), so a caller can tell what one delivery
    costs the machine, not only how long it takes."""
    import rclpy
    from rclpy.task import Future
    from std_msgs.msg import Header

    rclpy.init()
    node = rclpy.create_node('bench_ping')
    pub = node.create_publisher(Header, PING_TOPIC, _loop_qos())
    rtts_ns: list[int] = []
    sent_ns = 0
    resends = 0
    done = Future()
    msg = Header()

    def send(seq: int) -> None:
        nonlocal sent_ns
        msg.stamp.sec = seq
        sent_ns = time.perf_counter_ns()
        pub.publish(msg)

    def resend_first() -> None:
        nonlocal resends
        resends += 1
        send(0)

    cpu_at_warmup: list[float | None] = []

    def on_pong(reply: Header) -> None:
        received_ns = time.perf_counter_ns()
        seq = len(rtts_ns)
        if seq == warmup:
            cpu_at_warmup[:] = [time.process_time(),
                                _process_cpu_s(echo_pid) if echo_pid else None]
        if reply.stamp.sec < seq:  # a late copy of a handshake resend
            return
        if reply.stamp.sec > seq:
            done.set_exception(RuntimeError(f'reply {reply.stamp.sec} to ping {seq}'))
            return
        handshake.cancel()
        rtts_ns.append(received_ns - sent_ns)
        if len(rtts_ns) == warmup + n:
            done.set_result(None)
        else:
            send(seq + 1)

    sub = node.create_subscription(Header, PONG_TOPIC, on_pong, _loop_qos())
    deadline = time.monotonic() + MATCH_TIMEOUT_S
    while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
        if time.monotonic() > deadline:
            print(f'not matched within {MATCH_TIMEOUT_S} s: ping->echo '
                  f'{pub.get_subscription_count()}, echo->ping {sub.get_publisher_count()}',
                  file=sys.stderr)
            return 1
        time.sleep(0.01)

    # Matched here is only this side's view: the echo's reader may not have matched our
    # writer yet, and a volatile reader drops what arrives before that. So the first ping is
    # repeated until its reply arrives; after one round trip both directions are matched.
    handshake = node.create_timer(HANDSHAKE_PERIOD_S, resend_first)
    executor = _make_executor(executor_kind, node.context)
    executor.add_node(node)
    send(0)
    # One wall-clock budget for the whole run turns a lost reply into an error, not a hang.
    executor.spin_until_future_complete(done, timeout_sec=REPLY_TIMEOUT_S + 1e-3 * (warmup + n))
    cpu_end = [time.process_time(), _process_cpu_s(echo_pid) if echo_pid else None]
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    if not done.done():
        print(f'timed out after {len(rtts_ns)} of {warmup + n} round trips', file=sys.stderr)
        return 1
    done.result()  # raises on a mismatched reply
    cpu_us = [None if a is None or b is None else 1e6 * (b - a) / n
              for a, b in zip(cpu_at_warmup or [None, None], cpu_end)]
    result = {'rtts_us': [t / 1e3 for t in rtts_ns[warmup:]], 'handshake_resends': resends,
              'cpu_ping_us': cpu_us[0], 'cpu_echo_us': cpu_us[1]}
    print(RESULT_PREFIX + json.dumps(result), flush=True)
    return 0


# -- orchestration (no rclpy in this process) -----------------------------------------------

def _stop(process: subprocess.Popen[str]) -> None:
    """SIGINT the process group, SIGKILL it if it has not exited after STOP_TIMEOUT_S."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGINT)
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def measure_rtt_us(n: int = 2000, executor: str = 'events', *, warmup: int = 200,
                   raw: bool = False) -> dict[str, Any]:
    """Measure ``n`` round trips after ``warmup``; return statistics in microseconds.

    Keys: executor, raw, n, handshake_resends (first pings repeated before one was answered),
    median_us, p90_us, mean_us, min_us, max_us, and cpu_ping_us / cpu_echo_us (CPU time of
    each process per round trip, all threads; None without /proc).
    Raises RuntimeError (with the processes' output) if the run fails.
    """
    if executor not in EXECUTORS:
        raise ValueError(f'executor={executor!r}: must be one of {EXECUTORS}')
    domain_id = rosenv.allocate_domain_id()
    env = rosenv.ros_environment(domain_id)
    role = [sys.executable, str(Path(__file__).resolve()), '--executor', executor]
    popen_kw: dict[str, Any] = dict(env=env, text=True, start_new_session=True,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    echo = subprocess.Popen([*role, '--role', 'echo', *(['--raw'] if raw else [])], **popen_kw)
    ping = None
    try:
        ping = subprocess.Popen([*role, '--role', 'ping', '-n', str(n), '--warmup', str(warmup),
                                 '--echo-pid', str(echo.pid)], **popen_kw)
        try:
            out, err = ping.communicate(timeout=MATCH_TIMEOUT_S + REPLY_TIMEOUT_S + 1e-2 * n)
        except subprocess.TimeoutExpired:
            _stop(ping)
            out, err = ping.communicate()
    finally:  # also on Ctrl-C: the children are in sessions of their own
        if ping is not None:
            _stop(ping)
        _stop(echo)
        rosenv.release_domain_id(domain_id)
    results = [line for line in out.splitlines() if line.startswith(RESULT_PREFIX)]
    if ping.returncode != 0 or not results:
        echo_out, echo_err = echo.communicate()
        raise RuntimeError(f'ping exited with {ping.returncode}\n--- ping stderr:\n{err}'
                           f'\n--- echo (exit {echo.returncode}):\n{echo_out}{echo_err}')
    result = json.loads(results[0][len(RESULT_PREFIX):])
    rtts_us = result['rtts_us']
    return {
        'executor': executor,
        'raw': raw,
        'n': len(rtts_us),
        'handshake_resends': result['handshake_resends'],
        'median_us': statistics.median(rtts_us),
        'p90_us': statistics.quantiles(rtts_us, n=10)[-1],
        'mean_us': statistics.fmean(rtts_us),
        'min_us': min(rtts_us),
        'max_us': max(rtts_us),
        # CPU per timed round trip of each process (None where /proc is not available); a
        # round trip is two deliveries, each costing one send and one receive.
        'cpu_ping_us': result['cpu_ping_us'],
        'cpu_echo_us': result['cpu_echo_us'],
    }


def main() -> int:
    from hsv_msgs_py.status import ArgumentParser
    parser = ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('-n', type=int, default=2000, help='timed round trips')
    parser.add_argument('--warmup', type=int, default=200, help='untimed round trips first')
    parser.add_argument('--executor', choices=EXECUTORS, help=argparse.SUPPRESS)
    parser.add_argument('--role', choices=('ping', 'echo'), help=argparse.SUPPRESS)
    parser.add_argument('--raw', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--echo-pid', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == 'echo':
        return run_echo(args.executor, args.raw)
    if args.role == 'ping':
        return run_ping(args.executor, args.n, args.warmup, args.echo_pid)

    print(f'{"executor":<10}{"echo":<6}{"n":>6}{"median_us":>11}{"p90_us":>9}'
          f'{"mean_us":>9}{"min_us":>8}{"max_us":>9}{"resends":>9}')
    for executor, raw in (('events', False), ('events', True), ('single', False)):
        s = measure_rtt_us(args.n, executor, warmup=args.warmup, raw=raw)
        print(f'{executor:<10}{"raw" if raw else "msg":<6}{s["n"]:>6}{s["median_us"]:>11.0f}'
              f'{s["p90_us"]:>9.0f}{s["mean_us"]:>9.0f}{s["min_us"]:>8.0f}{s["max_us"]:>9.0f}'
              f'{s["handshake_resends"]:>9}',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
