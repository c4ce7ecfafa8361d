"""Replay a run bag on its topics, ``/clock`` driven from the bag (as ``ros2 bag play --clock``).

``hsv-replay BAG [--rate R] [--loop [N]] [--topics T [T ...] | --exclude T [T ...]]
[--start-offset S] [--playback-duration S | --playback-until T] [--remap OLD:=NEW ...]
[--no-clock] [--start-paused] [--wait-for-subscribers N] [--wait-for TOPIC:=N ...]
[--wait-for-ready ROLE[,ROLE]] [--qos-profile-overrides-path FILE] [--domain-id D]``, or
``hsv-replay BAG --eso-params FILE`` (write a live ESO's parameters).

* Messages go out as the bag holds them (serialized CDR), in bag order, on publishers of the
  bag's types offering the QoS each topic was recorded with (``offered_qos_profiles``; a
  ``--qos-profile-overrides-path`` YAML file, rosbag2's form, changes any of them).
* ``/clock``: before every message whose stamp advanced the time, a ``rosgraph_msgs/Clock``
  with that stamp, so nodes with ``use_sim_time`` see the bag's simulated time. The bag's own
  ``/clock`` is then not replayed. ``--no-clock``: no clock; a recorded ``/clock`` plays as is.
* ``--rate R``: 1.0 = real time, 2.0 twice as fast, 0 = as fast as the subscribers take it.
  ``--loop`` plays until Ctrl-C, ``--loop N`` N times (the clock jumps back at each pass).
  ``--start-offset S`` starts S seconds after the bag's first message;
  ``--playback-duration S`` plays S seconds of bag time from there, ``--playback-until T``
  stops at bag time T. ``--remap OLD:=NEW`` publishes bag topic OLD as NEW (parsed here, not
  by rcl).
* Pause, resume, step (as ``ros2 bag play``): services ``/replay/pause``, ``/replay/resume``,
  ``/replay/toggle_paused`` and ``/replay/play_next`` (std_srvs/Trigger; play_next publishes the
  next sample while paused), and on a terminal the keys space (pause/resume) and s (step).
  ``--start-paused`` waits for the first resume or step.
* Waits: ``--wait-for-subscribers N`` (every data topic), ``--wait-for TOPIC:=N`` (one topic),
  ``--wait-for-ready ROLE[,ROLE]`` (the project's nodes' announcements on ``hsv/run/ready``),
  with a deadline (``--wait-timeout``). At the end the replay waits (``--ack-timeout``) until
  every reliable subscriber acknowledged every message.
* Exit codes (the product's table): 0 at the end and on Ctrl-C / SIGTERM; 2 for a bag or usage
  error (one line on stderr, before anything is published); 3 when subscribers stopped
  taking messages for 10 s; 4 when the wait for subscribers timed out.
* ROS domain: ``--domain-id``, else ``$ROS_DOMAIN_ID``, else 0 (ROS's default domain, where a
  user's nodes are); loopback-only DDS (:func:`hsv_bringup.rosenv.ros_environment`).

Re-estimating a run with a live ESO node (the ESO's output topic excluded from the replay)::

    replay.sh RUN --eso-params eso.yaml        # the run's ESO parameters, from the bag
    python -m hsv_eso.node --ros-args -r __node:=eso --params-file eso.yaml &
    (a recorder, e.g. python -m hsv_bringup.recorder with the run's bag_path, duration_s, ...)
    replay.sh RUN --rate 0 --exclude hsv/eso/estimate --wait-for-subscribers 1 \\
        --wait-for hsv/measured:=2 --wait-for-ready eso,recorder

The ESO's messages on ``hsv/eso/estimate`` are then bit-for-bit the recorded ones.

Here: the player and the command. What is published when, and the options' checks:
:mod:`hsv_bringup.replay_plan` (ROS-free); pause, step and stop:
:mod:`hsv_bringup.replay_controls`; the ESO's parameter file:
:func:`hsv_bringup.scenario.eso_params_file`.
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from hsv_bag.messages import format_ns
from hsv_bag.rosbag2 import BagError
from hsv_bringup.replay_controls import SLEEP_SLICE_S, Controls, Stop, add_services, read_keyboard
from hsv_bringup.replay_plan import (
    CLOCK_TOPIC,
    LoadedBag,
    ReplayOptions,
    load_bag,
    options_of,
    output_name,
    plan,
    wall_offset_s,
)
from hsv_msgs_py import topics as T
from hsv_msgs_py.status import (
    EXIT_CONFIG,
    EXIT_LOOP,
    EXIT_OK,
    EXIT_WATCHDOG,
    console_entry,
    one_line,
)

WAIT_POLL_S = 0.02           # subscriber-count polling period while waiting
PUBLISH_STALL_S = 10.0       # wall time a full KEEP_ALL history may refuse publishing
STALL_RETRY_S = 0.002        # retry period of a refused publish


class ReplayStalled(RuntimeError):
    """Reliable subscribers stopped acknowledging: the replay cannot go on."""


def _qos_profile(prof: dict[str, Any] | None, topic: str) -> Any:
    """rclpy QoSProfile of a rosbag2 QoS entry (the contract's profile if none recorded)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if not prof:
        contract = T.contract_topic(topic)
        return T.qos_profile(contract.qos if contract else T.QOS_LOOP)
    history = HistoryPolicy[str(prof.get('history', 'keep_all')).upper()]
    depth = int(prof.get('depth', 0) or 0)
    if history == HistoryPolicy.KEEP_LAST and depth < 1:
        depth = 1
    return QoSProfile(history=history, depth=depth,
                      reliability=ReliabilityPolicy[str(prof.get('reliability',
                                                                 'reliable')).upper()],
                      durability=DurabilityPolicy[str(prof.get('durability',
                                                               'volatile')).upper()])


class Player:
    """Publishes a loaded bag; construct inside an rclpy context (see :func:`play`)."""

    def __init__(self, context: Any, loaded: LoadedBag, opts: ReplayOptions,
                 controls: Controls) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        self.opts, self.loaded, self.controls = opts, loaded, controls
        self.node = rclpy.create_node('replay', context=context)
        self.pubs: dict[str, Any] = {}
        for topic in loaded.selected:
            out = output_name(topic, opts)
            self.pubs[out] = self.node.create_publisher(
                T.message_class(loaded.types[topic]), out,
                _qos_profile(loaded.qos.get(topic), topic))
        self.clock_pub = None
        if opts.clock:
            self.clock_pub = self.node.create_publisher(
                T.message_class(T.CLOCK.type_name), output_name(CLOCK_TOPIC, opts),
                T.qos_profile(T.CLOCK.qos))
        self.ready_roles: set[str] = set()
        self.stalls = 0
        self.node.create_subscription(String, T.READY.name,
                                      lambda m: self.ready_roles.add(m.data),
                                      T.qos_profile(T.READY.qos))

        add_services(self.node, controls)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._spinning = True
        self._spin = threading.Thread(target=self._spin_loop, daemon=True, name='replay-spin')
        self._spin.start()

    def _spin_loop(self) -> None:
        while self._spinning:
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                return

    def _sleep_until(self, deadline: float) -> None:
        while True:
            self.controls.check()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            time.sleep(min(remaining, SLEEP_SLICE_S))

    def _all_publishers(self) -> dict[str, Any]:
        pubs = {t.lstrip('/'): p for t, p in self.pubs.items()}
        if self.clock_pub is not None:
            pubs[self.clock_pub.topic_name.lstrip('/')] = self.clock_pub
        return pubs

    def missing(self) -> list[str]:
        need = {t.lstrip('/'): self.opts.wait_for_subscribers for t in self.pubs}
        for topic, n in self.opts.wait_for:
            need[topic.lstrip('/')] = n
        pubs = self._all_publishers()
        out = [f'{pubs[t].topic_name} has {pubs[t].get_subscription_count()}/{n} subscribers'
               for t, n in need.items() if n > 0 and pubs[t].get_subscription_count() < n]
        return out + [f'role {r} has not announced ready on {T.READY.name}'
                      for r in self.opts.wait_for_ready if r not in self.ready_roles]

    def wait_for_subscribers(self) -> bool:
        """Wait for the subscriptions and the ready roles asked for, up to the deadline."""
        deadline = time.monotonic() + self.opts.wait_timeout_s
        announced = False
        while True:
            self.controls.check()
            missing = self.missing()
            if not missing:
                return True
            if not announced:
                print('replay: waiting for subscribers: ' + '; '.join(missing), flush=True)
                announced = True
            if time.monotonic() > deadline:
                print(f'hsv-replay: error: no subscribers after {self.opts.wait_timeout_s:g} s '
                      'of waiting: ' + '; '.join(missing), file=sys.stderr, flush=True)
                return False
            time.sleep(WAIT_POLL_S)

    def play_once(self) -> int:
        """One pass; returns the messages published (clock ticks not counted)."""
        rate = self.opts.rate
        count = 0
        wall0: float | None = None
        t0_ns = 0
        paused_s = 0.0
        for ev in plan(self.loaded.messages, self.loaded.selected, self.opts,
                       self.loaded.start_ns):
            if ev.is_clock and self.controls.paused:   # a new sample: pausing acts here
                p0 = time.monotonic()
                self.controls.wait_turn()
                paused_s += time.monotonic() - p0
            if wall0 is None:
                wall0, t0_ns = time.monotonic(), ev.t_ns
            elif rate > 0:
                self._sleep_until(wall0 + paused_s + wall_offset_s(ev.t_ns, t0_ns, rate))
            else:
                self.controls.check()
            pub = self.clock_pub if ev.is_clock else self.pubs[ev.topic]
            try:
                pub.publish(ev.raw)
            except RuntimeError:          # rclpy RCLError: a KEEP_ALL history is full
                self._publish_when_room(pub, ev)
            if not ev.is_clock:
                count += 1
        return count

    def _publish_when_room(self, pub: Any, ev: Any) -> None:
        """Retry a publish refused because a slow reliable subscriber holds the writer's
        KEEP_ALL history full; give up with a one-line error after PUBLISH_STALL_S."""
        deadline = time.monotonic() + PUBLISH_STALL_S
        self.stalls += 1
        while True:
            self.controls.check()
            time.sleep(STALL_RETRY_S)
            try:
                pub.publish(ev.raw)
                return
            except RuntimeError as exc:
                if time.monotonic() > deadline:
                    raise ReplayStalled(
                        f'{pub.topic_name}: the subscribers took no message for '
                        f'{PUBLISH_STALL_S:g} s (at t = {format_ns(ev.t_ns)} s): '
                        f'{one_line(exc)}') from None

    def wait_acked(self) -> bool:
        from rclpy.duration import Duration

        deadline = time.monotonic() + self.opts.ack_timeout_s
        ok = True
        for pub in self._all_publishers().values():
            left = max(0.0, deadline - time.monotonic())
            ok = pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and ok
        return ok

    def close(self) -> None:
        self._spinning = False
        self._spin.join(timeout=1.0)
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()


def play(loaded: LoadedBag, opts: ReplayOptions, domain_id: int) -> int:
    """Publish the bag in ROS domain ``domain_id`` (the process environment must already be
    the loopback-only one, see :func:`main`); returns the exit code."""
    controls = Controls(opts.start_paused)
    old = {s: signal.signal(s, controls) for s in (signal.SIGINT, signal.SIGTERM)}
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(args=[], context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    player = None
    code = EXIT_OK
    try:
        player = Player(context, loaded, opts, controls)
        msgs = loaded.messages
        rate = 'as fast as possible' if opts.rate <= 0 else f'rate {opts.rate:g}'
        passes = 'until Ctrl-C' if opts.loops == 0 else f'{opts.loops} pass(es)'
        print(f'replay: {loaded.path}: {len(msgs)} messages on {len(loaded.selected)} topics '
              f'({", ".join(output_name(t, opts) for t in loaded.selected)}), t = '
              f'{format_ns(min(t for _, t, _ in msgs))}..{format_ns(max(t for _, t, _ in msgs))}'
              f' s, start offset {opts.start_offset_s:g} s, {rate}, {passes}, clock '
              f'{"on" if opts.clock else "off"}, ROS domain {domain_id}', flush=True)
        if not player.wait_for_subscribers():
            return EXIT_WATCHDOG
        if opts.keyboard and sys.stdin.isatty():
            threading.Thread(target=read_keyboard, args=(controls,), daemon=True).start()
        print('replay: started' + (' (paused)' if opts.start_paused else ''), flush=True)
        start = time.monotonic()
        total = 0
        n = 0
        while opts.loops == 0 or n < opts.loops:
            total += player.play_once()
            n += 1
        stalls = (f' (waited {player.stalls} times for slow subscribers to make room)'
                  if player.stalls else '')
        print(f'replay: published {total} messages in {time.monotonic() - start:.3f} s'
              + stalls, flush=True)
        if not player.wait_acked():   # reliable readers have everything before we leave
            print(f'hsv-replay: warning: subscribers had not acknowledged every message '
                  f'{opts.ack_timeout_s:g} s after the end (slow subscribers may miss the last '
                  'ones; see --ack-timeout)', file=sys.stderr, flush=True)
        print('replay: finished', flush=True)
    except Stop as exc:
        print(f'replay: stopped by {exc}', flush=True)
    except ReplayStalled as exc:
        print(f'hsv-replay: error: {exc}', file=sys.stderr, flush=True)
        code = EXIT_LOOP
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if player is not None:
            player.close()
        context.try_shutdown()
    return code


# --------------------------------------------------------------------------------------------
# CLI


def build_parser() -> argparse.ArgumentParser:
    from hsv_msgs_py.status import ArgumentParser
    ap = ArgumentParser(
        prog='hsv-replay', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Options taking several topics (--topics, --exclude) must come after BAG. '
               'Exit codes: 0 done or Ctrl-C, 2 bag/usage error, 3 subscribers stalled, '
               '4 wait for subscribers timed out.')
    ap.add_argument('bag', metavar='BAG', help='bag directory, or run directory holding bag/')
    ap.add_argument('--rate', type=float, default=1.0, metavar='R',
                    help='1.0 = real time; 0 = as fast as possible (default 1.0)')
    ap.add_argument('--loop', nargs='?', type=int, const=0, default=None, metavar='N',
                    help='play again from the start: N passes in all, or until Ctrl-C')
    sel = ap.add_mutually_exclusive_group()
    sel.add_argument('--topics', nargs='+', metavar='T', help='play only these bag topics')
    sel.add_argument('--exclude', nargs='+', metavar='T', default=[],
                     help='play every bag topic but these')
    ap.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                    help='start S seconds after the first message of the bag')
    window = ap.add_mutually_exclusive_group()
    window.add_argument('--playback-duration', type=float, default=math.inf, metavar='S',
                        help='play S seconds of bag time (from the start offset)')
    window.add_argument('--playback-until', type=float, default=math.inf, metavar='T',
                        help='stop at bag time T [s]')
    ap.add_argument('--remap', action='append', default=[], metavar='OLD:=NEW',
                    help='publish bag topic OLD as NEW (repeatable)')
    ap.add_argument('--no-clock', dest='clock', action='store_false',
                    help='do not generate /clock (a recorded /clock is then replayed as is)')
    ap.add_argument('--start-paused', action='store_true',
                    help='start paused (resume with space, /replay/resume or play_next)')
    ap.add_argument('--no-keyboard', dest='keyboard', action='store_false',
                    help='do not read pause/step keys from the terminal')
    ap.add_argument('--qos-profile-overrides-path', default=None, metavar='FILE',
                    help='YAML topic -> {history, depth, reliability, durability} to offer '
                         'instead of the recorded QoS')
    ap.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                    help='wait until every played data topic has N matched subscriptions')
    ap.add_argument('--wait-for', action='append', default=[], metavar='TOPIC:=N',
                    help='wait for N subscriptions on this (output) topic (repeatable)')
    ap.add_argument('--wait-for-ready', action='append', default=[], metavar='ROLE[,ROLE]',
                    help='also wait until these nodes announced ready on hsv/run/ready')
    ap.add_argument('--wait-timeout', type=float, default=30.0, metavar='S',
                    help='deadline of the wait for subscribers (default 30 s)')
    ap.add_argument('--ack-timeout', type=float, default=30.0, metavar='S',
                    help='at the end, wait up to S seconds until reliable subscribers '
                         'acknowledged every message (default 30; 0 = do not wait)')
    ap.add_argument('--domain-id', type=int, default=None, metavar='D',
                    help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0)')
    ap.add_argument('--eso-params', default=None, metavar='FILE',
                    help='write the parameter file of a live ESO node for this run and exit')
    return ap


def main(argv: list[str] | None = None) -> int:
    from hsv_bringup.rosenv import apply_ros_environment, choose_domain

    args = build_parser().parse_args(argv)
    try:
        if args.eso_params is not None:
            from hsv_bringup.scenario import eso_params_file
            if Path(args.eso_params).exists():
                raise ValueError(f'--eso-params {args.eso_params} exists already: choose a new '
                                 'file (nothing is overwritten)')
            path = eso_params_file(args.bag, args.eso_params)
            print(f'hsv-replay: wrote {path}; start the ESO with: python -m hsv_eso.node '
                  f'--ros-args -r __node:=eso --params-file {path}', file=sys.stderr)
            return EXIT_OK
        opts = options_of(args)
        domain = choose_domain(args.domain_id, '--domain-id', default=0)
        loaded = load_bag(args.bag, opts)   # every bag / option error before ROS starts
    except (BagError, ValueError, OSError) as exc:
        print(f'hsv-replay: error: {one_line(exc)}', file=sys.stderr)
        return EXIT_CONFIG
    apply_ros_environment(domain)   # loopback-only DDS, before the first participant exists
    try:
        return play(loaded, opts, domain)
    except (BagError, ValueError, OSError) as exc:
        print(f'hsv-replay: error: {one_line(exc)}', file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:    # a Ctrl-C before the player's handler was installed
        return EXIT_OK


cli = console_entry(main)     # the console script; a closed pipe ends it quietly (status)

if __name__ == '__main__':
    cli()
