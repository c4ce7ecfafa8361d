"""Inspect a run bag: what ``ros2 bag info`` prints, the run's scenario, messages, CSV export.

``hsv-inspect BAG``                          what Jazzy's ``ros2 bag info`` prints, in its
                                             layout (files, size, storage, distro, duration,
                                             start/end, messages, topic and service lines),
                                             then the storage detail, the integrity check
                                             (every CRC), each topic's QoS, and the run info
                                             and scenario from ``custom_data``
``hsv-inspect BAG --echo TOPIC [--limit N]`` messages as YAML, one document per message (a
                                             named vector's values by name after it, the
                                             controller's internals with their units)
``hsv-inspect BAG --csv TOPIC [--out FILE]`` a topic as CSV (``time_s`` first; stdout without
                                             ``--out``)

``BAG`` is a bag directory (holding ``metadata.yaml``), a run directory holding ``bag/``, or the
bag's ``.mcap`` file. Storage ``mcap`` (ours) or ``sqlite3`` (``.db3``, read with rosbags; its
integrity check is sqlite3's ``PRAGMA integrity_check`` and the message counts against
``metadata.yaml``). Every error (missing, not closed, truncated or corrupt bag, unknown topic)
is one line on stderr with exit code 2, and nothing is printed or written from a bag that
fails its checks part way. ROS-free.

CSV columns
-----------
* named vectors (``hsv/true_state``, ``hsv/eso/estimate``, ``hsv/controller/internals``):
  one column per name, e.g. ``speed_mps``, ``f_hat_radps2`` (units in the names; a law's
  internals are the names it declares, their units are in the run info's ``internals`` and on
  the summary's ``Internals`` line);
* other JointStates (``hsv/measured``, ``hsv/fin_cmd``): ``<joint>.position``,
  ``<joint>.velocity``, ``<joint>.effort`` for the arrays the message fills, e.g.
  ``pitch.position, pitch.velocity, elevator.position, elevator.velocity``;
* ``hsv/reference``: ``phi_r_rad, phi_r_dot_radps, phi_r_ddot_radps2``;
* ``/clock``: no column beside ``time_s``.

``time_s`` is the header stamp (the sample's simulated time), written exactly from the integer
nanoseconds; values are written with ``repr`` (round-trip exact).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import sqlite3
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from hsv_bag.messages import echo, format_ns, internals_units, topic_or_error, write_csv
from hsv_bag.rosbag2 import (
    METADATA_NAME,
    Bag,
    BagError,
    open_bag,
    read_metadata,
    resolve_bag,
    verify,
)
from hsv_bag.runbag import RUN_KEY, SCENARIO_KEY
from hsv_msgs_py import topics as T
from hsv_msgs_py.status import EXIT_OK, ArgumentParser, command_error, console_entry


def human_size(n: int) -> str:
    """A size as ``ros2 bag info`` prints it: B without decimals, then KiB..TiB with one."""
    if n < 0:
        return 'missing'
    size, units = float(n), ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    i = 0
    while size >= 1024 and i < len(units) - 1:
        size /= 1024
        i += 1
    return f'{size:.0f} {units[i]}' if i == 0 else f'{size:.1f} {units[i]}'


def format_time_point(t_ns: int) -> str:
    """A time as ``ros2 bag info`` prints Start and End: local date and time, then the exact
    seconds, e.g. ``Jan  1 1970 00:00:02.000000000 (2.000000000)``."""
    sec, nsec = divmod(t_ns, T.NS_PER_S)
    tm = time.localtime(sec)
    return (f'{time.strftime("%b", tm)} {tm.tm_mday:2d} {tm.tm_year} '
            f'{time.strftime("%H:%M:%S", tm)}.{nsec:09d} ({format_ns(t_ns)})')


def _indent(text: str, pad: str = '  ') -> str:
    return '\n'.join(pad + line for line in text.rstrip().splitlines())


@dataclasses.dataclass(frozen=True)
class BagSummary:
    """What ``ros2 bag info`` shows of a bag, and what we check beside it."""

    path: Path
    storage: str                          # storage id: mcap or sqlite3
    files: list[str]
    size: int                             # bytes of the bag directory's files
    distro: str
    start_ns: int
    end_ns: int
    messages: int
    topics: list[tuple[str, str, int, str]]      # name, type, count, serialization format
    qos: dict[str, list[dict[str, Any]]]
    storage_detail: str
    integrity: str
    custom_data: dict[str, str]


def _is_service_event(name: str, type_name: str) -> bool:
    """rosbag2_cpp::is_service_event_topic: '.../_service_event' of a '.../srv/..._Event'."""
    return name.endswith('/_service_event') and '/srv/' in type_name \
        and type_name.endswith('_Event')


def _dir_size(bag: Path) -> int:
    return sum(f.stat().st_size for f in bag.iterdir() if f.is_file())


def _metadata_topics(info: dict[str, Any]) -> list[dict[str, Any]]:
    return [t.get('topic_metadata') or {} for t in info.get('topics_with_message_count') or []]


def summarize(bag: Bag) -> BagSummary:
    """The summary of an MCAP bag (counts and times from the verified MCAP summary)."""
    info, c = bag.info, bag.reader.contents
    by_name = {ch.topic: ch for ch in c.channels.values()}
    order = [t.get('name') for t in _metadata_topics(info) if t.get('name') in by_name]
    order += sorted(n for n in by_name if n not in order)
    topics = [(n, bag.topics[by_name[n].id][1], c.channel_counts.get(by_name[n].id, 0),
               by_name[n].message_encoding) for n in order]
    compression = sorted({ci.compression or 'none' for ci in c.chunks}) or ['none']
    return BagSummary(
        bag.path, str(info.get('storage_identifier', 'mcap')),
        list(info.get('relative_file_paths') or []), _dir_size(bag.path),
        str(info.get('ros_distro') or 'unknown'), c.start_ns if c.message_count else 0,
        c.end_ns if c.message_count else 0, c.message_count, topics,
        {t.get('name'): t.get('offered_qos_profiles') or [] for t in _metadata_topics(info)},
        f'{len(c.chunks)} chunks, compression {", ".join(compression)}',
        'every CRC checked (data section, chunks, summary): ok', bag.custom_data)


class Db3Bag:
    """A rosbag2 sqlite3 bag (``.db3``), read with rosbags: what :class:`~hsv_bag.rosbag2.Bag`
    offers the inspect commands (``path``, ``info``, ``topics``, ``custom_data``,
    ``iter_raw``)."""

    def __init__(self, bag: Path, info: dict[str, Any]) -> None:
        self.path, self.info = bag, info
        self.files = [bag / str(f) for f in info.get('relative_file_paths') or []]
        missing = [f.name for f in self.files if not f.is_file()]
        if missing or not self.files:
            raise BagError(f'{bag}: its storage file {missing[0] if missing else "(none)"} is '
                           'missing')
        self.topics = {i: (t.get('name', '?'), t.get('type', '?'))
                       for i, t in enumerate(_metadata_topics(info), start=1)}

    @property
    def custom_data(self) -> dict[str, str]:
        return {str(k): str(v) for k, v in (self.info.get('custom_data') or {}).items()}

    def _query(self, sql: str) -> list[tuple]:
        rows = []
        for f in self.files:
            try:
                with contextlib.closing(sqlite3.connect(f'file:{f}?mode=ro', uri=True)) as db:
                    rows += db.execute(sql).fetchall()
            except sqlite3.Error as exc:
                raise BagError(f'{f}: not a readable rosbag2 sqlite3 file ({exc})') from None
        return rows

    def check(self) -> tuple[dict[str, int], int, int]:
        """``PRAGMA integrity_check`` of every file, and the messages in it against
        ``metadata.yaml``: (count per topic, first and last log time)."""
        for f in self.files:
            bad = [r[0] for r in self._query_one(f, 'PRAGMA integrity_check') if r[0] != 'ok']
            if bad:
                raise BagError(f'{f}: sqlite3 integrity check failed: {bad[0]}')
        counts: dict[str, int] = {}
        for name, n in self._query('SELECT topics.name, COUNT(*) FROM messages JOIN topics ON '
                                   'topics.id = messages.topic_id GROUP BY topics.name'):
            counts[name] = counts.get(name, 0) + int(n)
        times = [t for row in self._query('SELECT MIN(timestamp), MAX(timestamp) FROM messages')
                 for t in row if t is not None]
        for t in _metadata_topics(self.info):
            want = next((int(x.get('message_count', 0))
                         for x in self.info.get('topics_with_message_count') or []
                         if (x.get('topic_metadata') or {}).get('name') == t.get('name')), 0)
            if counts.get(t.get('name'), 0) != want:
                raise BagError(f'{self.path}: metadata.yaml says {want} messages on '
                               f'{t.get("name")} but the storage holds '
                               f'{counts.get(t.get("name"), 0)}')
        return counts, (min(times) if times else 0), (max(times) if times else 0)

    def _query_one(self, f: Path, sql: str) -> list[tuple]:
        try:
            with contextlib.closing(sqlite3.connect(f'file:{f}?mode=ro', uri=True)) as db:
                return db.execute(sql).fetchall()
        except sqlite3.Error as exc:
            raise BagError(f'{f}: not a readable rosbag2 sqlite3 file ({exc})') from None

    def iter_raw(self, topics: list[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, serialized message) in log-time order (rosbags' reader)."""
        from rosbags.rosbag2 import Reader

        try:
            with Reader(self.path) as reader:
                conns = [c for c in reader.connections if topics is None or c.topic in topics]
                for conn, t_ns, raw in reader.messages(connections=conns):
                    yield conn.topic, int(t_ns), bytes(raw)
        except Exception as exc:          # rosbags' ReaderError and sqlite errors alike
            if isinstance(exc, BagError):
                raise
            raise BagError(f'{self.path}: {exc}') from None


def summarize_db3(bag: Db3Bag) -> BagSummary:
    counts, start, end = bag.check()
    info = bag.info
    topics = [(t.get('name', '?'), t.get('type', '?'), counts.get(t.get('name'), 0),
               t.get('serialization_format', 'cdr')) for t in _metadata_topics(info)]
    total = sum(counts.values())
    return BagSummary(
        bag.path, 'sqlite3', list(info.get('relative_file_paths') or []), _dir_size(bag.path),
        str(info.get('ros_distro') or 'unknown'), start if total else 0, end if total else 0,
        total, topics,
        {t.get('name'): t.get('offered_qos_profiles') or [] for t in _metadata_topics(info)},
        f'{len(bag.files)} file(s)', 'sqlite3 integrity_check of every file, message counts '
        'against metadata.yaml: ok', bag.custom_data)


def open_any(path: Path | str, check: bool = False) -> Bag | Db3Bag:
    """An MCAP bag (:func:`~hsv_bag.rosbag2.open_bag`, or :func:`~hsv_bag.rosbag2.verify` with
    ``check``) or a sqlite3 one (:class:`Db3Bag`), by the storage id in ``metadata.yaml``."""
    bag = resolve_bag(path)
    if (bag / METADATA_NAME).is_file():
        info = read_metadata(bag)
        if str(info.get('storage_identifier')) == 'sqlite3':
            return Db3Bag(bag, info)
    return verify(path) if check else open_bag(path)


def format_info(bag: Bag | Db3Bag) -> str:
    """``ros2 bag info`` (Jazzy's layout), then our checks: storage detail, integrity, QoS and
    the run's custom data."""
    s = summarize_db3(bag) if isinstance(bag, Db3Bag) else summarize(bag)
    pad = ' ' * 19
    services = [t for t in s.topics if _is_service_event(t[0], t[1])]
    topics = [t for t in s.topics if not _is_service_event(t[0], t[1])]
    lines = ['', 'Files:             ' + (s.files[0] if s.files else '')]
    lines += [pad + f for f in s.files[1:]]
    lines += [
        f'Bag size:          {human_size(s.size)}',
        f'Storage id:        {s.storage}',
        f'ROS Distro:        {s.distro}',
        f'Duration:          {format_ns(max(0, s.end_ns - s.start_ns))}s',
        f'Start:             {format_time_point(s.start_ns)}',
        f'End:               {format_time_point(s.end_ns)}',
        f'Messages:          {s.messages - sum(t[2] for t in services)}',
    ]
    for i, (name, type_name, count, fmt) in enumerate(topics):
        lines.append(('Topic information: ' if i == 0 else pad)
                     + f'Topic: {name} | Type: {type_name} | Count: {count} | '
                     f'Serialization Format: {fmt}')
    if not topics:
        lines.append('Topic information: ')
    lines.append(f'Service:           {len(services)}')
    for i, (name, type_name, count, fmt) in enumerate(services):
        lines.append(('Service information: ' if i == 0 else pad + '  ')
                     + f'Service: {name[:-len("/_service_event")]} | Type: '
                     f'{type_name[:-len("_Event")]} | Event Count: {count} | '
                     f'Serialization Format: {fmt}')
    if not services:
        lines.append('Service information: ')
    lines += ['', f'Bag:               {s.path}',
              f'Storage:           {s.storage}, {s.storage_detail}',
              f'Integrity:         {s.integrity}',
              'Times:             log times of the simulated clock (a run starts at 0)']
    units = internals_units(s.custom_data)
    if units:
        lines.append(f'Internals:         {T.INTERNALS.name}: '
                     + ', '.join(f'{n} [{u}]' for n, u in units.items()))
    width = max([len(t[0]) for t in s.topics] + [1])
    for i, (name, *_rest) in enumerate(s.topics):
        q = (s.qos.get(name) or [{}])[0] or {}
        qtext = (f'{q.get("reliability", "?")}/{q.get("history", "?")}/'
                 f'{q.get("durability", "?")}' if q else '?')
        lines.append(('QoS:               ' if i == 0 else pad) + f'{name:<{width}}  {qtext}')
    custom = dict(s.custom_data)
    run_text = custom.pop(RUN_KEY, None)
    scenario_text = custom.pop(SCENARIO_KEY, None)
    lines.append('')
    if run_text:
        lines += [f'Run (custom_data {RUN_KEY}):', _indent(run_text)]
    if scenario_text:
        lines += [f'Scenario (custom_data {SCENARIO_KEY}):', _indent(scenario_text)]
    for key, value in custom.items():
        lines += [f'custom_data {key}:', _indent(value)]
    if not (run_text or scenario_text or custom):
        lines.append('custom_data: none (not a bag written by the hsv tools)')
    return '\n'.join(lines)


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog='hsv-inspect', description=__doc__.split('\n\n')[0],
        epilog='BAG: a bag directory, a run directory holding bag/, or the .mcap file. '
               'Exit codes: 0 ok, 2 bag or usage error (one line on stderr).')
    ap.add_argument('bag', metavar='BAG')
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument('--echo', metavar='TOPIC', help='print the messages of TOPIC as YAML')
    mode.add_argument('--csv', metavar='TOPIC', help='export TOPIC as CSV (time_s first)')
    ap.add_argument('--limit', type=int, default=None, metavar='N',
                    help='--echo: print only the first N messages')
    ap.add_argument('--out', default=None, metavar='FILE',
                    help='--csv: output file (default: stdout)')
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.limit is not None and (args.echo is None or args.limit < 0):
        ap.error('--limit N needs --echo and N >= 0')
    if args.out is not None and args.csv is None:
        ap.error('--out needs --csv')
    try:
        if args.echo is not None:
            bag = open_any(args.bag)
            echo(bag, topic_or_error(bag, args.echo), args.limit, sys.stdout)
        elif args.csv is not None:
            bag = open_any(args.bag)
            topic = topic_or_error(bag, args.csv)
            if args.out is None:
                write_csv(bag, topic, sys.stdout)
            else:
                buf = io.StringIO()          # nothing is written if the bag fails midway
                n = write_csv(bag, topic, buf)
                Path(args.out).write_text(buf.getvalue())
                print(f'hsv-inspect: wrote {n} rows of {topic} to {args.out}', file=sys.stderr)
        else:
            print(format_info(open_any(args.bag, check=True)))
    except BrokenPipeError:               # `inspect.sh BAG --echo T | head`: console_entry
        raise                             # ends it quietly (EXIT_PIPE), as every command
    except (BagError, ValueError, OSError) as exc:   # broken bag, malformed message, --out
        return command_error('hsv-inspect', exc)
    return EXIT_OK


cli = console_entry(main)     # the console script; a closed pipe ends it quietly (status)

if __name__ == '__main__':
    cli()
