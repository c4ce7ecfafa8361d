"""Inspect a run bag: what ``ros2 bag info`` prints, the run's scenario, messages, CSV export.

``hsv-inspect BAG``                          files, sizes, storage, duration, start/end (sim
                                             time), per-topic type / count / serialization, and
                                             the run info and scenario from ``custom_data``
``hsv-inspect BAG --echo TOPIC [--limit N]`` messages as YAML, one document per message
``hsv-inspect BAG --csv TOPIC [--out FILE]`` a topic as CSV (``time_s`` first; stdout without
                                             ``--out``)

``BAG`` is a bag directory (holding ``metadata.yaml``), a run directory holding ``bag/``, or the
bag's ``.mcap`` file. Errors (missing, truncated or corrupt bag, unknown topic) are one line on
stderr with exit code 2. ROS-free (reads the bag with rosbags).

CSV columns
-----------
* named vectors (``hsv/true_state``, ``hsv/eso/estimate``, ``hsv/controller/internals``):
  one column per name, e.g. ``speed_mps``, ``f_hat_radps2`` (units in the names);
* other JointStates (``hsv/measured``, ``hsv/fin_cmd``): ``<joint>.position``,
  ``<joint>.velocity``, ``<joint>.effort`` for the arrays the message fills, e.g.
  ``pitch.position, pitch.velocity, elevator.position, elevator.velocity``;
* ``hsv/reference``: ``phi_r_rad, phi_r_dot_radps, phi_r_ddot_radps2``;
* any other message: its numeric fields flattened (``a.b``, arrays ``a.b[i]``, times as
  ``<field>_s``), strings and the header left out.

``time_s`` is the header stamp (the sample's simulated time; the bag time for messages without
a header), written exactly from the integer nanoseconds; values are written with ``repr``
(round-trip exact).
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import math
import sys
from pathlib import Path
from typing import Any, Iterator, TextIO

import yaml

from hsv_msgs_py import topics as T

from hsv_bringup.bag import RUN_KEY, SCENARIO_KEY, BagError, custom_data_of, iter_messages
from hsv_bringup.bag import open_reader

EXIT_OK = 0
EXIT_ERROR = 2

# JointStates whose ``name`` entries are field names with units (``position`` the values).
NAMED_VECTOR_TOPICS = (T.TRUE_STATE.name, T.ESTIMATE.name, T.INTERNALS.name)


# --------------------------------------------------------------------------------------------
# Shared by the bag tools (compare, replay)


def resolve_bag(path: Path | str) -> Path:
    """The bag directory for ``path``: a bag dir, a run dir holding ``bag/``, or the .mcap file.

    Raises :class:`BagError` (one line) saying what is missing.
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f'{p} does not exist')
    if p.is_file():
        if (p.parent / 'metadata.yaml').is_file():
            return p.parent
        raise BagError(f'{p} is a file, not a rosbag2 bag directory (no metadata.yaml next to '
                       'it)')
    if (p / 'metadata.yaml').is_file():
        return p
    if (p / 'bag' / 'metadata.yaml').is_file():
        return p / 'bag'
    if (p / 'bag').is_dir():
        raise BagError(f'{p / "bag"} is not a rosbag2 bag: metadata.yaml is missing '
                       '(the recording was not closed, or the file was deleted)')
    raise BagError(f'{p} is not a rosbag2 bag: no metadata.yaml (give a bag directory or a '
                   'run directory holding bag/)')


def one_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).strip().splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


def format_ns(t_ns: int) -> str:
    """Exact seconds of an integer nanosecond time, e.g. ``12.340000000``."""
    sign = '-' if t_ns < 0 else ''
    sec, nsec = divmod(abs(t_ns), T.NS_PER_S)
    return f'{sign}{sec}.{nsec:09d}'


def match_topic(name: str, topics: list[str]) -> str | None:
    """The bag topic ``name`` means (a leading '/' is optional: bag topics are stored as
    written, ``/clock`` but ``hsv/measured``)."""
    if name in topics:
        return name
    want = name.lstrip('/')
    for t in topics:
        if t.lstrip('/') == want:
            return t
    return None


# --------------------------------------------------------------------------------------------
# info


@dataclasses.dataclass(frozen=True)
class TopicInfo:
    name: str
    type_name: str
    count: int
    serialization_format: str


@dataclasses.dataclass(frozen=True)
class BagInfo:
    path: Path
    files: list[tuple[str, int]]        # (relative path, size in bytes)
    bag_size: int                       # every file of the bag directory, bytes
    storage_id: str
    ros_distro: str
    start_ns: int
    duration_ns: int
    message_count: int
    topics: list[TopicInfo]
    custom_data: dict[str, str]

    @property
    def end_ns(self) -> int:
        return self.start_ns + self.duration_ns


def bag_info(path: Path | str) -> BagInfo:
    """What ``ros2 bag info`` shows, from metadata.yaml and the storage file's summary."""
    bag = resolve_bag(path)
    try:
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text()) or {}
        info = meta['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f'{bag}/metadata.yaml is not a rosbag2 metadata file: '
                       f'{one_line(exc)}') from None
    reader = open_reader(bag)   # also checks the storage files are readable
    try:
        topics = [TopicInfo(c.topic, c.msgtype, int(c.msgcount),
                            getattr(c.ext, 'serialization_format', 'cdr'))
                  for c in reader.connections]
        message_count = int(reader.message_count)
        start_ns = int(reader.start_time) if message_count else 0
    finally:
        reader.close()
    files = []
    for rel in info.get('relative_file_paths', []) or []:
        f = bag / rel
        files.append((str(rel), f.stat().st_size if f.is_file() else -1))
    size = sum(f.stat().st_size for f in bag.iterdir() if f.is_file())
    duration = int(((info.get('duration') or {}).get('nanoseconds')) or 0)
    return BagInfo(path=bag, files=files, bag_size=size,
                   storage_id=str(info.get('storage_identifier', '?')),
                   ros_distro=str(info.get('ros_distro', '?')), start_ns=start_ns,
                   duration_ns=duration, message_count=message_count,
                   topics=sorted(topics, key=lambda t: t.name), custom_data=custom_data_of(bag))


def human_size(n: int) -> str:
    if n < 0:
        return 'missing'
    size = float(n)
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if size < 1024 or unit == 'GiB':
            return f'{size:.0f} {unit}' if unit == 'B' else f'{size:.1f} {unit}'
        size /= 1024
    return f'{n} B'


def _indent(text: str, pad: str = '  ') -> str:
    return '\n'.join(pad + line for line in text.rstrip().splitlines())


def format_info(info: BagInfo) -> str:
    lines = [f'Bag:               {info.path}']
    for i, (name, size) in enumerate(info.files):
        head = 'Files:             ' if i == 0 else '                   '
        lines.append(f'{head}{name} ({human_size(size)})')
    width = max([len(t.name) for t in info.topics] + [1])
    lines += [
        f'Bag size:          {human_size(info.bag_size)}',
        f'Storage id:        {info.storage_id}',
        f'ROS Distro:        {info.ros_distro}',
        f'Duration:          {format_ns(info.duration_ns)} s',
        f'Start:             {format_ns(info.start_ns)} s (sim time)',
        f'End:               {format_ns(info.end_ns)} s (sim time)',
        f'Messages:          {info.message_count}',
    ]
    for i, t in enumerate(info.topics):
        head = 'Topic information: ' if i == 0 else '                   '
        lines.append(f'{head}Topic: {t.name:<{width}} | Type: {t.type_name} | '
                     f'Count: {t.count} | Serialization Format: {t.serialization_format}')
    if not info.topics:
        lines.append('Topic information: (no topics)')
    custom = dict(info.custom_data)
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


# --------------------------------------------------------------------------------------------
# echo


def to_plain(value: Any) -> Any:
    """A rosbags message as plain Python data (dicts, lists, numbers, strings)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not f.name.startswith('__')}
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    return value


def _stamp_ns(msg: Any, bag_ns: int) -> int:
    header = getattr(msg, 'header', None)
    if header is not None:
        return int(header.stamp.sec) * T.NS_PER_S + int(header.stamp.nanosec)
    clock = getattr(msg, 'clock', None)
    if clock is not None and hasattr(clock, 'nanosec'):
        return int(clock.sec) * T.NS_PER_S + int(clock.nanosec)
    return bag_ns


def format_message(topic: str, index: int, bag_ns: int, msg: Any) -> str:
    """One YAML document: a comment line with topic, index and stamp, the fields, and for a
    JointState its values by name (as comments)."""
    stamp = _stamp_ns(msg, bag_ns)
    head = f'--- # {topic} #{index}  stamp {format_ns(stamp)} s'
    if stamp != bag_ns:
        head += f'  (bag time {format_ns(bag_ns)} s)'
    body = yaml.safe_dump(to_plain(msg), sort_keys=False, default_flow_style=None, width=100,
                          allow_unicode=True)
    lines = [head, body.rstrip()]
    names = list(getattr(msg, 'name', []) or [])
    if names and hasattr(msg, 'position'):
        arrays = [(a, list(getattr(msg, a))) for a in ('position', 'velocity', 'effort')]
        arrays = [(a, v) for a, v in arrays if len(v) == len(names)]
        width = max(len(n) for n in names)
        lines.append('# by name:')
        for i, n in enumerate(names):
            if [a for a, _ in arrays] == ['position']:
                vals = repr(float(arrays[0][1][i]))
            else:
                vals = ', '.join(f'{a} {float(v[i])!r}' for a, v in arrays)
            lines.append(f'#   {n:<{width}}  {vals}')
    return '\n'.join(lines)


# --------------------------------------------------------------------------------------------
# csv


def _flatten_generic(value: Any, prefix: str, out: dict[str, float]) -> None:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        names = [f.name for f in dataclasses.fields(value) if not f.name.startswith('__')]
        if names == ['sec', 'nanosec']:               # builtin_interfaces/Time, Duration
            out[f'{prefix}_s'] = int(value.sec) + int(value.nanosec) * 1e-9
            return
        for n in names:
            if n == 'header' and not prefix:
                continue
            _flatten_generic(getattr(value, n), f'{prefix}.{n}' if prefix else n, out)
        return
    if isinstance(value, (str, bytes)):
        return
    if hasattr(value, 'tolist'):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _flatten_generic(v, f'{prefix}[{i}]', out)
        return
    if isinstance(value, (bool, int, float)):
        out[prefix] = value


def csv_row(topic: str, msg: Any) -> dict[str, float]:
    """The CSV columns of one message (without ``time_s``), by the rules in the module doc."""
    if topic.lstrip('/') == T.REFERENCE.name:
        r, rd, rdd = T.reference_values(msg)
        return {'phi_r_rad': r, 'phi_r_dot_radps': rd, 'phi_r_ddot_radps2': rdd}
    names = getattr(msg, 'name', None)
    if names is not None and hasattr(msg, 'position') and hasattr(msg, 'effort'):
        names = list(names)
        if topic.lstrip('/') in NAMED_VECTOR_TOPICS:
            return {n: float(v) for n, v in zip(names, msg.position)}
        row: dict[str, float] = {}
        arrays = [(a, list(getattr(msg, a))) for a in ('position', 'velocity', 'effort')]
        for i, n in enumerate(names):
            for a, v in arrays:
                if i < len(v):
                    row[f'{n}.{a}'] = float(v[i])
        return row
    out: dict[str, float] = {}
    _flatten_generic(msg, '', out)
    return out


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return str(v)


def write_csv(bag: Path, topic: str, out: TextIO) -> int:
    """Write ``topic`` as CSV; returns the number of rows. Columns: the union, first seen
    first (a column a message lacks stays empty)."""
    rows: list[tuple[int, dict[str, float]]] = []
    columns: dict[str, None] = {}
    for _topic, bag_ns, msg in iter_messages(bag, (topic,)):
        row = csv_row(topic, msg)
        for k in row:
            columns.setdefault(k, None)
        rows.append((_stamp_ns(msg, bag_ns), row))
    writer = csv.writer(out, lineterminator='\n')
    writer.writerow(['time_s', *columns])
    for t_ns, row in rows:
        writer.writerow([format_ns(t_ns), *(_cell(row[c]) if c in row else '' for c in columns)])
    return len(rows)


# --------------------------------------------------------------------------------------------
# CLI


def _topic_or_error(bag: Path, name: str) -> str:
    reader = open_reader(bag)
    try:
        topics = sorted(c.topic for c in reader.connections)
    finally:
        reader.close()
    found = match_topic(name, topics)
    if found is None:
        raise BagError(f'topic {name!r} is not in {bag}: its topics are '
                       + (', '.join(topics) or '(none)'))
    return found


def echo(bag: Path, topic: str, limit: int | None, out: TextIO) -> int:
    n = 0
    it: Iterator[tuple[str, int, Any]] = iter_messages(bag, (topic,))
    try:
        for _topic, bag_ns, msg in it:
            if limit is not None and n >= limit:
                break
            print(format_message(topic, n, bag_ns, msg), file=out)
            n += 1
    finally:
        it.close()  # type: ignore[attr-defined]
    return n


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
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
        bag = resolve_bag(args.bag)
        if args.echo is not None:
            echo(bag, _topic_or_error(bag, args.echo), args.limit, sys.stdout)
        elif args.csv is not None:
            topic = _topic_or_error(bag, args.csv)
            if args.out is None:
                write_csv(bag, topic, sys.stdout)
            else:
                buf = io.StringIO()          # nothing is written if the bag fails midway
                n = write_csv(bag, topic, buf)
                Path(args.out).write_text(buf.getvalue())
                print(f'hsv-inspect: wrote {n} rows of {topic} to {args.out}', file=sys.stderr)
        else:
            print(format_info(bag_info(bag)))
    except BrokenPipeError:               # `inspect.sh BAG --echo T | head`
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except (BagError, ValueError, OSError) as exc:   # broken bag, malformed message, --out
        print(f'hsv-inspect: error: {one_line(exc)}', file=sys.stderr)
        return EXIT_ERROR
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
