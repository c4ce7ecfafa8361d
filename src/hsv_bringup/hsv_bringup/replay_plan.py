"""What a replay publishes, and when: the ROS-free half of ``hsv-replay``.

* :class:`ReplayOptions`: the command line's choices (rate, loops, topic selection, remaps,
  start offset and playback window, clock, waits, QoS overrides, pausing), checked by
  :func:`options_of`;
* :func:`select_topics`, :func:`output_name`, :func:`plan`: the events of one pass, each sample's
  messages preceded by a ``/clock`` tick with its stamp (as ``ros2 bag play --clock``);
* :func:`recorded_qos`: the QoS each topic was recorded with (``offered_qos_profiles`` in
  metadata.yaml), which the player offers again, unless a QoS override file says otherwise;
* :func:`load_bag`: every check before a ROS entity exists.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from hsv_bag.messages import format_ns, match_topic
from hsv_bag.rosbag2 import BagError, open_bag
from hsv_msgs_py import topics as T

CLOCK_TOPIC = T.CLOCK.name


@dataclasses.dataclass(frozen=True)
class ReplayOptions:
    rate: float = 1.0
    loops: int = 1                        # passes; 0 = until Ctrl-C
    topics: tuple[str, ...] | None = None
    exclude: tuple[str, ...] = ()
    start_offset_s: float = 0.0
    playback_duration_s: float = math.inf  # play this much bag time from the start offset
    playback_until_s: float = math.inf     # stop at this bag time
    remap: tuple[tuple[str, str], ...] = ()
    clock: bool = True
    wait_for_subscribers: int = 0
    wait_for: tuple[tuple[str, int], ...] = ()
    wait_timeout_s: float = 30.0
    wait_for_ready: tuple[str, ...] = ()
    ack_timeout_s: float = 30.0
    start_paused: bool = False
    keyboard: bool = True                  # space: pause/resume, s: step, when stdin is a TTY
    qos_overrides: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)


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


_QOS_KEYS = {'history': ('keep_all', 'keep_last'), 'reliability': ('reliable', 'best_effort'),
             'durability': ('volatile', 'transient_local')}


def load_qos_overrides(path: str) -> dict[str, dict[str, Any]]:
    """A ``--qos-profile-overrides-path`` file (rosbag2's form: topic -> {history, depth,
    reliability, durability}), checked key by key."""
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except OSError as exc:
        raise BagError(f'--qos-profile-overrides-path {path}: cannot read ({exc.strerror})'
                       ) from None
    except yaml.YAMLError:
        raise BagError(f'--qos-profile-overrides-path {path}: not valid YAML') from None
    if not isinstance(data, dict):
        raise BagError(f'--qos-profile-overrides-path {path}: expected a mapping of topics')
    out = {}
    for topic, prof in data.items():
        if not isinstance(prof, dict):
            raise BagError(f'--qos-profile-overrides-path {path}: {topic}: expected a mapping')
        for key, value in prof.items():
            if key == 'depth':
                if not isinstance(value, int) or value < 0:
                    raise BagError(f'QoS override {topic}.depth = {value!r}: allowed an integer '
                                   '>= 0')
            elif key in _QOS_KEYS:
                if str(value).lower() not in _QOS_KEYS[key]:
                    raise BagError(f'QoS override {topic}.{key} = {value!r}: allowed '
                                   + ', '.join(_QOS_KEYS[key]))
            else:
                raise BagError(f'QoS override {topic}.{key}: unknown key, allowed depth, '
                               + ', '.join(_QOS_KEYS))
        out[str(topic)] = dict(prof)
    return out


def options_of(args: argparse.Namespace) -> ReplayOptions:
    """The options of a parsed ``hsv-replay`` command line, checked (BagError, one line)."""
    if not args.start_offset >= 0:
        raise BagError(f'--start-offset {args.start_offset:g}: must be >= 0')
    if args.wait_for_subscribers < 0:
        raise BagError(f'--wait-for-subscribers {args.wait_for_subscribers}: must be >= 0')
    if not args.ack_timeout >= 0:
        raise BagError(f'--ack-timeout {args.ack_timeout:g}: must be >= 0')
    if not args.wait_timeout > 0:
        raise BagError(f'--wait-timeout {args.wait_timeout:g}: must be > 0')
    if args.rate != args.rate:   # NaN
        raise BagError('--rate nan: give a number (0 = as fast as possible)')
    if args.loop is not None and args.loop < 0:
        raise BagError(f'--loop {args.loop}: give the number of passes (>= 1), or none for '
                       'until Ctrl-C')
    if not args.playback_duration > 0 or not args.playback_until >= 0:
        raise BagError('--playback-duration must be > 0 s and --playback-until >= 0 s')
    return ReplayOptions(
        rate=args.rate, loops=1 if args.loop is None else args.loop,
        topics=tuple(args.topics) if args.topics is not None else None,
        exclude=tuple(args.exclude or ()), start_offset_s=args.start_offset,
        playback_duration_s=args.playback_duration, playback_until_s=args.playback_until,
        remap=tuple(parse_remap(r) for r in args.remap), clock=args.clock,
        wait_for_subscribers=args.wait_for_subscribers,
        wait_for=tuple(parse_wait_for(w) for w in args.wait_for),
        wait_timeout_s=args.wait_timeout, ack_timeout_s=args.ack_timeout,
        wait_for_ready=tuple(r for text in args.wait_for_ready for r in text.split(',') if r),
        start_paused=args.start_paused, keyboard=args.keyboard,
        qos_overrides=(load_qos_overrides(args.qos_profile_overrides_path)
                       if args.qos_profile_overrides_path else {}))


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
        if _norm(old) == _norm(topic) or topic.endswith('/' + _norm(old)):
            return new
    return topic


@dataclasses.dataclass(frozen=True)
class Event:
    t_ns: int          # bag time
    topic: str         # output topic (after remapping); CLOCK output for clock ticks
    raw: bytes
    is_clock: bool = False


def window_ns(opts: ReplayOptions, first_ns: int) -> tuple[int, float]:
    """[start, end] bag times a pass plays."""
    start = first_ns + round(opts.start_offset_s * T.NS_PER_S)
    end = min(start + opts.playback_duration_s * T.NS_PER_S,
              opts.playback_until_s * T.NS_PER_S)
    return start, end


def plan(messages: Iterable[tuple[str, int, bytes]], selected: Iterable[str],
         opts: ReplayOptions, first_ns: int) -> Iterator[Event]:
    """One pass of the replay: the selected messages in the playback window, each preceded by
    a clock tick when its stamp advanced the time (``opts.clock``)."""
    selected = set(selected)
    start_ns, end_ns = window_ns(opts, first_ns)
    clock_out = output_name(CLOCK_TOPIC, opts)
    out_names = {t: output_name(t, opts) for t in selected}
    last_ns: int | None = None
    for topic, t_ns, raw in messages:
        if t_ns < start_ns or topic not in selected:
            continue
        if t_ns > end_ns:
            break
        if opts.clock and (last_ns is None or t_ns > last_ns):
            yield Event(t_ns, clock_out, T.CLOCK_CODEC.encode(t_ns), True)
            last_ns = t_ns
        yield Event(t_ns, out_names[topic], raw)


def wall_offset_s(t_ns: int, t0_ns: int, rate: float) -> float:
    """Wall seconds after the start at which the message of bag time ``t_ns`` is due."""
    if rate <= 0:
        return 0.0
    return (t_ns - t0_ns) / T.NS_PER_S / rate


def recorded_qos(info: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Topic -> the first offered QoS profile recorded in metadata.yaml (rosbag2 form)."""
    out = {}
    for entry in info.get('topics_with_message_count', []) or []:
        meta = entry.get('topic_metadata', {}) or {}
        profiles = meta.get('offered_qos_profiles') or []
        if isinstance(profiles, str):            # metadata version <= 8: a YAML string
            try:
                profiles = yaml.safe_load(profiles) or []
            except yaml.YAMLError:
                profiles = []
        if profiles and isinstance(profiles[0], dict):
            out[str(meta.get('name'))] = dict(profiles[0])
    return out


@dataclasses.dataclass(frozen=True)
class LoadedBag:
    path: Path
    types: dict[str, str]                       # bag topic -> message type
    messages: list[tuple[str, int, bytes]]      # selected topics only, bag order
    selected: list[str]
    start_ns: int                               # the bag's first message (all topics)
    qos: dict[str, dict[str, Any]]              # bag topic -> QoS to offer (rosbag2 form)


def load_bag(bag: Path | str, opts: ReplayOptions) -> LoadedBag:
    """Read and check everything before any ROS entity exists (errors are BagError)."""
    b = open_bag(bag)
    types = {topic: type_name for topic, type_name in b.topics.values()}
    contents = b.reader.contents
    start_ns = contents.start_ns if contents.message_count else 0
    selected = select_topics(list(types), opts)
    if not selected:
        raise BagError(f'nothing to play: no topic of {b.path} is selected')
    published = {output_name(t, opts) for t in selected}
    if opts.clock:
        published.add(output_name(CLOCK_TOPIC, opts))
    for topic, _n in opts.wait_for:
        if _norm(topic) not in {_norm(p) for p in published}:
            raise BagError(f'--wait-for {topic}: not a published topic (published: '
                           + ', '.join(sorted(published)) + ')')
    for name in opts.qos_overrides:
        if match_topic(name, list(types)) is None:
            raise BagError(f'QoS override for {name!r}: not a topic of the bag (its topics are '
                           + ', '.join(sorted(types)) + ')')
    for t in selected:
        try:
            T.message_class(types[t])
        except (ImportError, AttributeError, ValueError):
            raise BagError(f'cannot publish {t}: message type {types[t]} is not installed'
                           ) from None
    messages = [(topic, t_ns, bytes(raw)) for topic, t_ns, raw in b.iter_raw(selected)]
    if not messages:
        raise BagError(f'{b.path} holds no messages on the selected topics')
    last_ns = max(t for _, t, _ in messages)
    start, end = window_ns(opts, start_ns)
    if start > last_ns:
        raise BagError(f'--start-offset {opts.start_offset_s:g} s is past the last selected '
                       f'message (t = {format_ns(last_ns)} s, bag start {format_ns(start_ns)} s)')
    if end < start:
        raise BagError(f'--playback-until {opts.playback_until_s:g} s is before the start of '
                       f'the playback ({format_ns(start)} s)')
    qos = recorded_qos(b.info)
    for name, prof in opts.qos_overrides.items():
        qos[match_topic(name, list(types))] = {**qos.get(match_topic(name, list(types)), {}),
                                               **prof}
    return LoadedBag(b.path, types, messages, selected, start_ns, qos)
