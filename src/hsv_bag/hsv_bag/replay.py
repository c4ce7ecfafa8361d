"""Replay a run bag on its topics, ``/clock`` driven from the bag (as ``ros2 bag play --clock``).

``hsv-replay BAG [--rate R] [--loop] [--topics T [T ...] | --exclude T [T ...]]
[--start-offset S] [--remap OLD:=NEW ...] [--no-clock] [--wait-for-subscribers N]
[--wait-for TOPIC:=N ...] [--wait-for-ready ROLE[,ROLE]] [--wait-timeout S] [--ack-timeout S]
[--domain-id D]``, or ``hsv-replay BAG --eso-params FILE`` (write a live ESO's parameters).

* Messages go out as the bag holds them (serialized CDR, ``publish(raw bytes)``), on publishers
  of the bag's types with the topic contract's QoS (loop topics RELIABLE, KEEP_ALL, VOLATILE;
  topics outside the contract get the loop QoS too), in bag order.
* ``/clock``: before every message whose stamp advanced the time, a ``rosgraph_msgs/Clock``
  with that stamp is published (QoS of the contract's ``/clock``), so nodes running with
  ``use_sim_time`` see the bag's simulated time, ticked before the data of each sample. The
  bag's own ``/clock`` messages are not replayed then (they carry the same times). With
  ``--no-clock`` no clock is generated and a recorded ``/clock`` is replayed like any topic.
* ``--rate R``: 1.0 = real time (the bag's stamps paced on the wall clock), 2.0 twice as fast;
  ``--rate 0`` (or any rate <= 0) = as fast as possible: back to back, the subscribers'
  speed setting the pace (the loop QoS is reliable and keeps all, so nothing is dropped; see
  the end-of-replay wait below). A large rate, e.g. 1e9, is the same in effect.
* ``--topics`` / ``--exclude`` select the bag topics to play (a leading '/' is optional);
  ``--start-offset S`` starts S seconds after the bag's first message; ``--remap OLD:=NEW``
  (repeatable) publishes bag topic OLD as NEW; ``--loop`` plays again from the start until
  Ctrl-C (the clock jumps back at each pass).
* ``--wait-for-subscribers N``: before the first message, wait until every data topic played
  (``/clock`` excluded) has at least N matched subscriptions; ``--wait-for TOPIC:=N`` (topic as
  published, after remapping; repeatable) asks for N on that topic, e.g. 2 on ``hsv/measured``
  when a live ESO and a recorder both take it. Samples published before a subscription is
  matched are lost, so a live node must be matched first. The wait has a deadline
  (``--wait-timeout``, default 30 s): then a one-line error naming the topics short of
  subscribers, exit code 4. ``--wait-for-ready ROLE[,ROLE]`` also waits for those nodes'
  announcements on ``hsv/run/ready`` (the project's nodes announce once all their endpoints
  are matched both ways, e.g. the ESO once its output has its two subscribers): this closes
  the race between a live node's *output* and its consumers, which the replay cannot see.
* At the end the replay waits (``--ack-timeout``, default 30 s) until every reliable
  subscriber acknowledged every message, as ``ros2 bag play --wait-for-all-acked`` does, so a
  slow subscriber still gets the last samples. (Fast DDS acknowledges on its heartbeat, every
  3 s by default, so this adds up to 3 s.) At ``--rate 0`` a slow reliable subscriber fills the
  KEEP_ALL history and publishing waits for room; 10 s without room ends the replay.
* Exit codes: 0 at the end and on Ctrl-C / SIGTERM; 2 for a bag or usage error (one line on
  stderr, before anything is published); 3 when subscribers stopped taking messages for 10 s;
  4 when the wait for subscribers timed out.
* ROS environment: loopback-only DDS (:func:`hsv_msgs_py.rosenv.ros_environment`), domain
  ``--domain-id`` or else ``$ROS_DOMAIN_ID`` (``scripts/replay.sh`` reserves one) or else 0.

Re-estimating a run with a live ESO node (the ESO's output topic excluded from the replay)::

    replay.sh RUN --eso-params eso.yaml        # writes the ESO's parameters from the bag
    python -m hsv_eso.node --ros-args -r __node:=eso --params-file eso.yaml &
    (a recorder, e.g. python -m hsv_bringup.recorder with the run's bag_path, duration_s, ...)
    replay.sh RUN --rate 0 --exclude hsv/eso/estimate --wait-for-subscribers 1 \\
        --wait-for hsv/measured:=2 --wait-for-ready eso,recorder
        # (and --wait-for hsv/true_state:=2 with live b0)

(The ESO announces ready once its output has its two subscribers, controller and recorder;
with a recorder alone, leave ``eso`` out of ``--wait-for-ready``.)

The ESO's messages on ``hsv/eso/estimate`` are then bit-for-bit the recorded ones: the same
code runs on the same recorded inputs and stamps.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import yaml

from hsv_msgs_py import topics as T

from hsv_bringup.bag import RUN_KEY, SCENARIO_KEY, BagError, custom_data_of, iter_raw
from hsv_bringup.bag import open_reader
from hsv_bringup.inspect import format_ns, match_topic, one_line, resolve_bag

EXIT_OK = 0
EXIT_ERROR = 2
EXIT_WAIT_TIMEOUT = 4
WAIT_POLL_S = 0.02           # subscriber-count polling period while waiting
SLEEP_SLICE_S = 0.05         # longest single sleep, so Ctrl-C is seen promptly
PUBLISH_STALL_S = 10.0       # wall time a full KEEP_ALL history may refuse publishing
STALL_RETRY_S = 0.002        # retry period of a refused publish
EXIT_STALLED = 3
CLOCK_TOPIC = T.CLOCK.name
CONTRACT = {_name.lstrip('/'): _topic for _name, _topic in T.BY_NAME.items()}


# --------------------------------------------------------------------------------------------
# The plan (ROS-free)


@dataclasses.dataclass(frozen=True)
class ReplayOptions:
    rate: float = 1.0
    loop: bool = False
    topics: tuple[str, ...] | None = None
    exclude: tuple[str, ...] = ()
    start_offset_s: float = 0.0
    remap: tuple[tuple[str, str], ...] = ()
    clock: bool = True
    wait_for_subscribers: int = 0
    wait_for: tuple[tuple[str, int], ...] = ()
    wait_timeout_s: float = 30.0
    wait_for_ready: tuple[str, ...] = ()
    ack_timeout_s: float = 30.0


def parse_remap(text: str) -> tuple[str, str]:
    old, sep, new = text.partition(':=')
    if not sep or not old or not new:
        raise BagError(f'--remap {text!r}: expected OLD:=NEW, e.g. hsv/measured:=replay/measured')
    return old, new


def parse_wait_for(text: str) -> tuple[str, int]:
    topic, sep, count = text.partition(':=')
    if not sep or not topic or not count.isdigit():
        raise BagError(f'--wait-for {text!r}: expected TOPIC:=N, e.g. hsv/measured:=2')
    return topic, int(count)


def _norm(name: str) -> str:
    return name.lstrip('/')


def select_topics(bag_topics: Sequence[str], opts: ReplayOptions) -> list[str]:
    """The bag topics to play, in bag-topic order. Raises BagError for a name not in the bag."""
    def resolve(names: Iterable[str], what: str) -> set[str]:
        out = set()
        for n in names:
            found = match_topic(n, list(bag_topics))
            if found is None:
                raise BagError(f'{what} {n!r} is not a topic of the bag: its topics are '
                               + ', '.join(sorted(bag_topics)))
            out.add(found)
        return out

    chosen = set(bag_topics) if opts.topics is None else resolve(opts.topics, '--topics')
    chosen -= resolve(opts.exclude, '--exclude')
    resolve((old for old, _ in opts.remap), '--remap')
    if opts.clock:          # the generated clock replaces the recorded one
        chosen = {t for t in chosen if _norm(t) != _norm(CLOCK_TOPIC)}
    return [t for t in bag_topics if t in chosen]


def output_name(topic: str, opts: ReplayOptions) -> str:
    for old, new in opts.remap:
        if _norm(old) == _norm(topic):
            return new
    return topic


@dataclasses.dataclass(frozen=True)
class Event:
    t_ns: int          # bag time
    topic: str         # output topic (after remapping); CLOCK output for clock ticks
    raw: bytes
    is_clock: bool = False


def plan(messages: Iterable[tuple[str, int, bytes]], selected: Iterable[str],
         opts: ReplayOptions, first_ns: int) -> Iterator[Event]:
    """One pass of the replay: the selected messages from ``first_ns + start offset`` on, each
    preceded by a clock tick when its stamp advanced the time (``opts.clock``)."""
    selected = set(selected)
    start_ns = first_ns + round(opts.start_offset_s * T.NS_PER_S)
    clock_out = output_name(CLOCK_TOPIC, opts)
    out_names = {t: output_name(t, opts) for t in selected}
    last_ns: int | None = None
    for topic, t_ns, raw in messages:
        if t_ns < start_ns or topic not in selected:
            continue
        if opts.clock and (last_ns is None or t_ns > last_ns):
            yield Event(t_ns, clock_out, T.CLOCK_CODEC.encode(t_ns), True)
            last_ns = t_ns
        yield Event(t_ns, out_names[topic], raw)


def wall_offset_s(t_ns: int, t0_ns: int, rate: float) -> float:
    """Wall seconds after the start at which the message of bag time ``t_ns`` is due."""
    if rate <= 0:
        return 0.0
    return (t_ns - t0_ns) / T.NS_PER_S / rate


# --------------------------------------------------------------------------------------------
# Live ESO parameters


def eso_params_file(bag: Path | str, path: Path | str, node_name: str = 'eso') -> Path:
    """Write the ROS parameter file of a live ESO node for the run in ``bag``.

    The configuration is ``node_configs(scenario, controller).eso`` of the scenario stored in
    the bag (``custom_data`` ``hsv.scenario``), the same derivation the offline runner and the
    node graph use, flattened under ``/<node_name>: ros__parameters:`` with ``use_sim_time``.
    """
    from hsv_msgs_py.config import ConfigError, flatten, from_mapping

    from hsv_bringup.scenario import CONTROLLERS, Scenario, node_configs

    b = resolve_bag(bag)
    custom = custom_data_of(b)
    text = custom.get(SCENARIO_KEY, '')
    if not text:
        raise BagError(f'{b} has no scenario in its custom_data ({SCENARIO_KEY}): cannot '
                       'configure a live ESO for it')
    try:
        scenario = from_mapping(Scenario, yaml.safe_load(text) or {})
    except (ConfigError, yaml.YAMLError) as exc:
        raise BagError(f'{b}: the stored scenario is not valid: {one_line(exc)}') from None
    info = yaml.safe_load(custom.get(RUN_KEY, '') or '{}') or {}
    controller = info.get('controller', 'none') if isinstance(info, dict) else 'none'
    if controller not in CONTROLLERS:
        controller = 'none'
    cfg = node_configs(scenario, controller).eso
    doc = {f'/{node_name}': {'ros__parameters': {'use_sim_time': True, **flatten(cfg)}}}
    out = Path(path)
    out.write_text(f'# ESO parameters for a live re-estimation of {b} (hsv-replay).\n'
                   + yaml.safe_dump(doc, sort_keys=False))
    return out


# --------------------------------------------------------------------------------------------
# The player (rclpy)


class Stop(Exception):
    """Ctrl-C or SIGTERM."""


class ReplayStalled(RuntimeError):
    """Reliable subscribers stopped acknowledging: the replay cannot go on."""


class Stopper:
    """SIGINT / SIGTERM set a flag the player checks between messages and sleeps."""

    def __init__(self) -> None:
        self.signal: str | None = None

    def __call__(self, signum: int, _frame: Any) -> None:
        self.signal = signal.Signals(signum).name

    def check(self) -> None:
        if self.signal is not None:
            raise Stop(self.signal)


@dataclasses.dataclass(frozen=True)
class LoadedBag:
    path: Path
    types: dict[str, str]                       # bag topic -> message type
    messages: list[tuple[str, int, bytes]]      # selected topics only, bag order
    selected: list[str]
    start_ns: int                               # the bag's first message (all topics)


class Player:
    """Publishes a loaded bag; construct inside an rclpy context (see :func:`play`)."""

    def __init__(self, context: Any, loaded: LoadedBag, opts: ReplayOptions,
                 stopper: Stopper) -> None:
        import rclpy

        self.opts = opts
        self.messages = loaded.messages
        self.selected = loaded.selected
        types = loaded.types
        selected = loaded.selected
        self._check = stopper.check
        self.node = rclpy.create_node('replay', context=context)
        self.pubs: dict[str, Any] = {}
        for topic in selected:
            contract = CONTRACT.get(_norm(topic))
            qos = T.qos_profile(contract.qos if contract else T.QOS_LOOP)
            self.pubs[output_name(topic, opts)] = self.node.create_publisher(
                T.message_class(types[topic]), output_name(topic, opts), qos)
        self.clock_pub = None
        if opts.clock:
            self.clock_pub = self.node.create_publisher(
                T.message_class(T.CLOCK.type_name), output_name(CLOCK_TOPIC, opts),
                T.qos_profile(T.CLOCK.qos))
        self.first_ns = loaded.start_ns
        self.ready_roles: set[str] = set()
        self.stalls = 0
        self.executor = None
        if opts.wait_for_ready:
            from rclpy.executors import SingleThreadedExecutor
            from std_msgs.msg import String

            self.node.create_subscription(String, T.READY.name,
                                          lambda m: self.ready_roles.add(m.data),
                                          T.qos_profile(T.READY.qos))
            self.executor = SingleThreadedExecutor(context=context)
            self.executor.add_node(self.node)

    def _sleep_until(self, deadline: float) -> None:
        while True:
            self._check()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            time.sleep(min(remaining, SLEEP_SLICE_S))

    # -- phases ------------------------------------------------------------------------------

    def required(self) -> dict[str, int]:
        """Subscriptions to wait for, by normalised output topic."""
        need = {_norm(topic): self.opts.wait_for_subscribers for topic in self.pubs}
        for topic, n in self.opts.wait_for:
            need[_norm(topic)] = n
        return {t: n for t, n in need.items() if n > 0}

    def _all_publishers(self) -> dict[str, Any]:
        """Every publisher by normalised output name (no leading '/')."""
        pubs = {_norm(t): p for t, p in self.pubs.items()}
        if self.clock_pub is not None:
            pubs[_norm(self.clock_pub.topic_name)] = self.clock_pub
        return pubs

    def missing(self, need: dict[str, int]) -> list[str]:
        pubs = self._all_publishers()
        out = []
        for topic, n in need.items():
            pub = pubs[topic]
            have = pub.get_subscription_count()
            if have < n:
                out.append(f'{pub.topic_name} has {have}/{n} subscribers')
        return out

    def wait_for_subscribers(self) -> bool:
        """Wait for the subscriptions and the ready roles asked for, up to the deadline."""
        need = self.required()
        if not need and not self.opts.wait_for_ready:
            return True
        deadline = time.monotonic() + self.opts.wait_timeout_s
        announced = False
        while True:
            self._check()
            missing = self.missing(need)
            missing += [f'role {r} has not announced ready on {T.READY.name}'
                        for r in self.opts.wait_for_ready if r not in self.ready_roles]
            if not missing:
                return True
            if not announced:
                print('replay: waiting for subscribers: ' + '; '.join(missing), flush=True)
                announced = True
            if time.monotonic() > deadline:
                print(f'hsv-replay: error: no subscribers after {self.opts.wait_timeout_s:g} s '
                      'of waiting: ' + '; '.join(missing), file=sys.stderr, flush=True)
                return False
            if self.executor is not None:
                self.executor.spin_once(timeout_sec=WAIT_POLL_S)
            else:
                time.sleep(WAIT_POLL_S)

    def play_once(self) -> int:
        """One pass; returns the messages published (clock ticks not counted)."""
        rate = self.opts.rate
        count = 0
        wall0: float | None = None
        t0_ns = 0
        clock = self.clock_pub
        pubs = self.pubs
        for ev in plan(self.messages, self.selected, self.opts, self.first_ns):
            if wall0 is None:
                wall0, t0_ns = time.monotonic(), ev.t_ns
            elif rate > 0:
                self._sleep_until(wall0 + wall_offset_s(ev.t_ns, t0_ns, rate))
            else:
                self._check()
            pub = clock if ev.is_clock else pubs[ev.topic]
            try:
                pub.publish(ev.raw)
            except RuntimeError:          # rclpy RCLError: a KEEP_ALL history is full
                self._publish_when_room(pub, ev)
            if not ev.is_clock:
                count += 1
        return count

    def _publish_when_room(self, pub: Any, ev: Event) -> None:
        """Retry a publish refused because a slow reliable subscriber holds the writer's
        KEEP_ALL history full (Fast DDS frees it when the subscriber acknowledges); give up
        with a one-line error after PUBLISH_STALL_S of refusals."""
        deadline = time.monotonic() + PUBLISH_STALL_S
        self.stalls += 1
        while True:
            self._check()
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
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()


def load_bag(bag: Path | str, opts: ReplayOptions) -> LoadedBag:
    """Read and check everything before any ROS entity exists (errors are BagError)."""
    b = resolve_bag(bag)
    reader = open_reader(b)
    try:
        types = {c.topic: c.msgtype for c in reader.connections}
        start_ns = int(reader.start_time) if reader.message_count else 0
    finally:
        reader.close()
    selected = select_topics(list(types), opts)
    if not selected:
        raise BagError(f'nothing to play: no topic of {b} is selected')
    published = {output_name(t, opts) for t in selected}
    if opts.clock:
        published.add(output_name(CLOCK_TOPIC, opts))
    for topic, _n in opts.wait_for:
        if topic not in published and '/' + _norm(topic) not in {'/' + _norm(p)
                                                                  for p in published}:
            raise BagError(f'--wait-for {topic}: not a published topic (published: '
                           + ', '.join(sorted(published)) + ')')
    for t in selected:
        try:
            T.message_class(types[t])
        except (ImportError, AttributeError, ValueError):
            raise BagError(f'cannot publish {t}: message type {types[t]} is not installed'
                           ) from None
    messages = [(topic, t_ns, raw if isinstance(raw, bytes) else bytes(raw))
                for topic, t_ns, raw in iter_raw(b, tuple(selected))]
    if not messages:
        raise BagError(f'{b} holds no messages on the selected topics')
    last_ns = max(t for _, t, _ in messages)
    if start_ns + round(opts.start_offset_s * T.NS_PER_S) > last_ns:
        raise BagError(f'--start-offset {opts.start_offset_s:g} s is past the last selected '
                       f'message (t = {format_ns(last_ns)} s, bag start {format_ns(start_ns)} s)')
    return LoadedBag(b, types, messages, selected, start_ns)


def play(bag: Path | str | LoadedBag, opts: ReplayOptions, domain_id: int) -> int:
    """Publish the bag in ROS domain ``domain_id`` (the process environment must already be
    the loopback-only one, see :func:`main`); returns the exit code."""
    loaded = bag if isinstance(bag, LoadedBag) else load_bag(bag, opts)
    b, messages, selected = loaded.path, loaded.messages, loaded.selected
    stopper = Stopper()
    old = {s: signal.signal(s, stopper) for s in (signal.SIGINT, signal.SIGTERM)}
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    player = None
    code = EXIT_OK
    try:
        player = Player(context, loaded, opts, stopper)
        t_first = min(t for _, t, _ in messages)
        t_last = max(t for _, t, _ in messages)
        rate = 'as fast as possible' if opts.rate <= 0 else f'rate {opts.rate:g}'
        print(f'replay: {b}: {len(messages)} messages on {len(selected)} topics '
              f'({", ".join(output_name(t, opts) for t in selected)}), t = {format_ns(t_first)}'
              f'..{format_ns(t_last)} s, start offset {opts.start_offset_s:g} s, {rate}, '
              f'clock {"on" if opts.clock else "off"}, ROS domain {domain_id}', flush=True)
        if not player.wait_for_subscribers():
            code = EXIT_WAIT_TIMEOUT
            return code
        print('replay: started', flush=True)
        start = time.monotonic()
        total = 0
        while True:
            total += player.play_once()
            if not opts.loop:
                break
        stalls = (f' (waited {player.stalls} times for slow subscribers to make room)'
                  if player.stalls else '')
        print(f'replay: published {total} messages in {time.monotonic() - start:.3f} s'
              + stalls, flush=True)
        acked = player.wait_acked()   # reliable readers have everything before we leave
        if not acked:
            print(f'hsv-replay: warning: subscribers had not acknowledged every message '
                  f'{opts.ack_timeout_s:g} s after the end (slow subscribers may miss the last '
                  'ones; see --ack-timeout)', file=sys.stderr, flush=True)
        print('replay: finished', flush=True)
    except Stop as exc:
        print(f'replay: stopped by {exc}', flush=True)
    except ReplayStalled as exc:
        print(f'hsv-replay: error: {exc}', file=sys.stderr, flush=True)
        code = EXIT_STALLED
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
    ap = argparse.ArgumentParser(
        prog='hsv-replay', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Options taking several topics (--topics, --exclude) must come after BAG. '
               'Exit codes: 0 done or Ctrl-C, 2 bag/usage error, 4 wait for subscribers '
               'timed out.')
    ap.add_argument('bag', metavar='BAG', help='bag directory, or run directory holding bag/')
    ap.add_argument('--rate', type=float, default=1.0, metavar='R',
                    help='1.0 = real time; 0 = as fast as possible (default 1.0)')
    ap.add_argument('--loop', action='store_true', help='play again from the start until Ctrl-C')
    sel = ap.add_mutually_exclusive_group()
    sel.add_argument('--topics', nargs='+', metavar='T', help='play only these bag topics')
    sel.add_argument('--exclude', nargs='+', metavar='T', default=[],
                     help='play every bag topic but these')
    ap.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                    help='start S seconds after the first message of the bag')
    ap.add_argument('--remap', action='append', default=[], metavar='OLD:=NEW',
                    help='publish bag topic OLD as NEW (repeatable)')
    ap.add_argument('--no-clock', dest='clock', action='store_false',
                    help='do not generate /clock (a recorded /clock is then replayed as is)')
    ap.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                    help='wait until every played data topic has N matched subscriptions')
    ap.add_argument('--wait-for', action='append', default=[], metavar='TOPIC:=N',
                    help='wait for N subscriptions on this (output) topic (repeatable)')
    ap.add_argument('--wait-for-ready', action='append', default=[], metavar='ROLE[,ROLE]',
                    help='also wait until these nodes announced ready on hsv/run/ready '
                         '(e.g. eso,recorder; repeatable)')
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


def options_of(args: argparse.Namespace) -> ReplayOptions:
    if args.start_offset < 0:
        raise BagError(f'--start-offset {args.start_offset:g}: must be >= 0')
    if args.wait_for_subscribers < 0:
        raise BagError(f'--wait-for-subscribers {args.wait_for_subscribers}: must be >= 0')
    if not args.ack_timeout >= 0:
        raise BagError(f'--ack-timeout {args.ack_timeout:g}: must be >= 0')
    if not args.wait_timeout > 0:
        raise BagError(f'--wait-timeout {args.wait_timeout:g}: must be > 0')
    if args.rate != args.rate:   # NaN
        raise BagError('--rate nan: give a number (0 = as fast as possible)')
    return ReplayOptions(
        rate=args.rate, loop=args.loop,
        topics=tuple(args.topics) if args.topics is not None else None,
        exclude=tuple(args.exclude or ()), start_offset_s=args.start_offset,
        remap=tuple(parse_remap(r) for r in args.remap), clock=args.clock,
        wait_for_subscribers=args.wait_for_subscribers,
        wait_for=tuple(parse_wait_for(w) for w in args.wait_for),
        wait_timeout_s=args.wait_timeout, ack_timeout_s=args.ack_timeout,
        wait_for_ready=tuple(r for text in args.wait_for_ready for r in text.split(',') if r))


def _domain_id(arg: int | None) -> int:
    if arg is not None:
        if not 0 <= arg <= 101:
            raise BagError(f'--domain-id {arg}: allowed 0..101')
        return arg
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if env:
        if not env.isdigit() or not 0 <= int(env) <= 101:
            raise BagError(f'ROS_DOMAIN_ID={env!r}: allowed 0..101')
        return int(env)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.eso_params is not None:
            if Path(args.eso_params).exists():
                raise ValueError(f'--eso-params {args.eso_params} exists already: choose a new '
                                 'file (nothing is overwritten)')
            path = eso_params_file(args.bag, args.eso_params)
            print(f'hsv-replay: wrote {path}; start the ESO with: python -m hsv_eso.node '
                  f'--ros-args -r __node:=eso --params-file {path}', file=sys.stderr)
            return EXIT_OK
        opts = options_of(args)
        domain = _domain_id(args.domain_id)
        loaded = load_bag(args.bag, opts)   # every bag / option error before ROS starts
    except (BagError, ValueError, OSError) as exc:
        print(f'hsv-replay: error: {one_line(exc)}', file=sys.stderr)
        return EXIT_ERROR
    # Loopback-only DDS on the chosen domain, before the first participant exists.
    from hsv_msgs_py.rosenv import REMOVED_VARIABLES, ros_environment
    env = ros_environment(domain)
    for name in REMOVED_VARIABLES:
        os.environ.pop(name, None)
    os.environ.update(env)
    try:
        return play(loaded, opts, domain)
    except (BagError, ValueError, OSError) as exc:
        print(f'hsv-replay: error: {one_line(exc)}', file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:    # a Ctrl-C before the player's handler was installed
        return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
