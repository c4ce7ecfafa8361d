"""Inspect a run bag: what ``ros2 bag info`` prints, the run's scenario, messages, CSV export.

``hsv-inspect BAG``                          files, sizes, storage, duration, start/end (sim
                                             time), per-topic type / count / QoS, the integrity
                                             check (every CRC), and the run info and scenario
                                             from ``custom_data``
``hsv-inspect BAG --echo TOPIC [--limit N]`` messages as YAML, one document per message
``hsv-inspect BAG --csv TOPIC [--out FILE]`` a topic as CSV (``time_s`` first; stdout without
                                             ``--out``)

``BAG`` is a bag directory (holding ``metadata.yaml``), a run directory holding ``bag/``, or the
bag's ``.mcap`` file. Every error (missing, not closed, truncated or corrupt bag, unknown topic)
is one line on stderr with exit code 2, and nothing is printed or written from a bag that
fails its checks part way. ROS-free.

CSV columns
-----------
* named vectors (``hsv/true_state``, ``hsv/eso/estimate``, ``hsv/controller/internals``):
  one column per name, e.g. ``speed_mps``, ``f_hat_radps2`` (units in the names);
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
import csv
import io
import math
import sys
from pathlib import Path
from typing import Any, TextIO

import yaml

from hsv_bag.rosbag2 import Bag, BagError, open_bag, verify
from hsv_bag.runbag import RUN_KEY, SCENARIO_KEY
from hsv_msgs_py import topics as T
from hsv_msgs_py.codecs import decode_joint_state, decode_pitch_trajectory, stamp_of
from hsv_msgs_py.status import EXIT_OK, ArgumentParser, command_error

# JointStates whose ``name`` entries are field names with units (``position`` the values).
NAMED_VECTOR_TOPICS = (T.TRUE_STATE.name, T.ESTIMATE.name, T.INTERNALS.name)


def format_ns(t_ns: int) -> str:
    """Exact seconds of an integer nanosecond time, e.g. ``12.340000000``."""
    sign = '-' if t_ns < 0 else ''
    sec, nsec = divmod(abs(t_ns), T.NS_PER_S)
    return f'{sign}{sec}.{nsec:09d}'


def match_topic(name: str, topics: list[str]) -> str | None:
    """The bag topic ``name`` means: exact, or without the leading '/', or the contract topic it
    names inside a namespace ('hsv/measured' matches '/run1/hsv/measured')."""
    if name in topics:
        return name
    want = name.lstrip('/')
    for t in topics:
        if t.lstrip('/') == want:
            return t
    for t in topics:
        if t.endswith('/' + want):
            return t
    return None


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


def format_info(bag: Bag) -> str:
    """``ros2 bag info`` plus the integrity check and the run's custom data."""
    info, c = bag.info, bag.reader.contents
    files = list(info.get('relative_file_paths') or [])
    size = sum(f.stat().st_size for f in bag.path.iterdir() if f.is_file())
    counts = {cid: c.channel_counts.get(cid, 0) for cid in c.channels}
    qos = {t['topic_metadata']['name']: t['topic_metadata'].get('offered_qos_profiles') or []
           for t in info.get('topics_with_message_count', [])}
    compression = sorted({ci.compression or 'none' for ci in c.chunks}) or ['none']
    duration = c.end_ns - c.start_ns if c.message_count else 0
    lines = [f'Bag:               {bag.path}']
    for i, name in enumerate(files):
        f = bag.path / name
        head = 'Files:             ' if i == 0 else '                   '
        lines.append(f'{head}{name} ({human_size(f.stat().st_size if f.is_file() else -1)})')
    lines += [
        f'Bag size:          {human_size(size)}',
        f'Storage id:        {info.get("storage_identifier", "?")} (chunks: {len(c.chunks)}, '
        f'compression {", ".join(compression)})',
        f'ROS Distro:        {info.get("ros_distro", "?")}',
        f'Duration:          {format_ns(duration)} s',
        f'Start:             {format_ns(c.start_ns if c.message_count else 0)} s (sim time)',
        f'End:               {format_ns(c.end_ns if c.message_count else 0)} s (sim time)',
        f'Messages:          {c.message_count}',
        'Integrity:         every CRC checked (data section, chunks, summary): ok',
    ]
    rows = sorted(c.channels.values(), key=lambda ch: ch.topic)
    width = max([len(ch.topic) for ch in rows] + [1])
    for i, ch in enumerate(rows):
        head = 'Topic information: ' if i == 0 else '                   '
        q = qos.get(ch.topic) or [{}]
        qtext = f'{q[0].get("reliability", "?")}/{q[0].get("history", "?")}/' \
                f'{q[0].get("durability", "?")}' if q and q[0] else '?'
        lines.append(f'{head}Topic: {ch.topic:<{width}} | Type: {bag.topics[ch.id][1]} | '
                     f'Count: {counts[ch.id]} | Serialization Format: {ch.message_encoding} | '
                     f'QoS: {qtext}')
    if not rows:
        lines.append('Topic information: (no topics)')
    custom = dict(bag.custom_data)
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
# Decoding any contract message into plain data (the contract's own decoders, no second one)


def message_fields(type_name: str, raw: bytes) -> dict[str, Any]:
    """A serialized contract message as plain data (the fields of its ROS type)."""
    t_ns = stamp_of(raw) if type_name != 'std_msgs/msg/String' else None
    if type_name == 'rosgraph_msgs/msg/Clock':
        return {'clock': {'sec': t_ns // T.NS_PER_S, 'nanosec': t_ns % T.NS_PER_S}}
    if type_name == 'std_msgs/msg/String':
        return {'data': T.STRING_CODEC.decode(raw)}
    stamp = {'sec': t_ns // T.NS_PER_S, 'nanosec': t_ns % T.NS_PER_S}
    if type_name == 'sensor_msgs/msg/JointState':
        _t, names, pos, vel, eff = decode_joint_state(raw)
        return {'header': {'stamp': stamp, 'frame_id': ''}, 'name': list(names),
                'position': list(pos), 'velocity': list(vel), 'effort': list(eff)}
    if type_name == 'trajectory_msgs/msg/JointTrajectory':
        _t, (p, v, a) = decode_pitch_trajectory(raw)
        return {'header': {'stamp': stamp, 'frame_id': ''}, 'joint_names': [T.PITCH_JOINT],
                'points': [{'positions': [p], 'velocities': [v], 'accelerations': [a],
                            'effort': [], 'time_from_start': {'sec': 0, 'nanosec': 0}}]}
    raise BagError(f'message type {type_name} is not one of the contract\'s types: this tool '
                   'reads run bags')


def _decoded(bag: Bag, topic: str, raw: bytes) -> dict[str, Any]:
    type_name = next(tt for tt_topic, tt in bag.topics.values() if tt_topic == topic)
    try:
        return message_fields(type_name, raw)
    except (ValueError, IndexError, UnicodeDecodeError) as exc:
        raise BagError(f'bag {bag.path}: malformed {topic} message: {exc}') from None


def format_message(topic: str, index: int, bag_ns: int, fields: dict[str, Any]) -> str:
    """One YAML document: a comment line with topic, index and stamp, the fields, and for a
    JointState its values by name (as comments)."""
    stamp = (fields.get('header') or {}).get('stamp') or fields.get('clock')
    t_ns = stamp['sec'] * T.NS_PER_S + stamp['nanosec'] if stamp else bag_ns
    head = f'--- # {topic} #{index}  stamp {format_ns(t_ns)} s'
    if t_ns != bag_ns:
        head += f'  (bag time {format_ns(bag_ns)} s)'
    body = yaml.safe_dump(fields, sort_keys=False, default_flow_style=None, width=100,
                          allow_unicode=True)
    lines = [head, body.rstrip()]
    names = fields.get('name') or []
    if names:
        arrays = [(a, fields[a]) for a in ('position', 'velocity', 'effort')
                  if len(fields[a]) == len(names)]
        width = max(len(n) for n in names)
        lines.append('# by name:')
        for i, n in enumerate(names):
            if [a for a, _ in arrays] == ['position']:
                vals = repr(float(arrays[0][1][i]))
            else:
                vals = ', '.join(f'{a} {float(v[i])!r}' for a, v in arrays)
            lines.append(f'#   {n:<{width}}  {vals}')
    return '\n'.join(lines)


def csv_row(topic: str, fields: dict[str, Any]) -> dict[str, float]:
    """The CSV columns of one message (without ``time_s``), by the rules in the module doc."""
    contract = T.contract_topic(topic)
    if contract is T.REFERENCE:
        p = fields['points'][0]
        return {'phi_r_rad': p['positions'][0], 'phi_r_dot_radps': p['velocities'][0],
                'phi_r_ddot_radps2': p['accelerations'][0]}
    if 'name' in fields:
        names = fields['name']
        if contract is not None and contract.name in NAMED_VECTOR_TOPICS:
            return {n: float(v) for n, v in zip(names, fields['position'])}
        row: dict[str, float] = {}
        for i, n in enumerate(names):
            for a in ('position', 'velocity', 'effort'):
                if i < len(fields[a]):
                    row[f'{n}.{a}'] = float(fields[a][i])
        return row
    return {}


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return str(v)


def write_csv(bag: Bag, topic: str, out: TextIO) -> int:
    """Write ``topic`` as CSV; returns the number of rows. Columns: the union, first seen
    first (a column a message lacks stays empty). All is read (and checked) before writing."""
    rows: list[tuple[int, dict[str, float]]] = []
    columns: dict[str, None] = {}
    for _topic, bag_ns, raw in bag.iter_raw([topic]):
        fields = _decoded(bag, topic, raw)
        row = csv_row(topic, fields)
        for k in row:
            columns.setdefault(k, None)
        stamp = (fields.get('header') or {}).get('stamp') or fields.get('clock')
        rows.append((stamp['sec'] * T.NS_PER_S + stamp['nanosec'] if stamp else bag_ns, row))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator='\n')
    writer.writerow(['time_s', *columns])
    for t_ns, row in rows:
        writer.writerow([format_ns(t_ns), *(_cell(row[c]) if c in row else '' for c in columns)])
    out.write(buf.getvalue())
    return len(rows)


def echo(bag: Bag, topic: str, limit: int | None, out: TextIO) -> int:
    """Print the messages as YAML; everything printed is checked (a corrupt chunk before the
    limit is an error, not a partial listing)."""
    docs = []
    for i, (_topic, bag_ns, raw) in enumerate(bag.iter_raw([topic])):
        if limit is not None and i >= limit:
            break
        docs.append(format_message(topic, i, bag_ns, _decoded(bag, topic, raw)))
    if docs:
        print('\n'.join(docs), file=out)
    return len(docs)


def topic_or_error(bag: Bag, name: str) -> str:
    topics = sorted(t for t, _ in bag.topics.values())
    found = match_topic(name, topics)
    if found is None:
        raise BagError(f'topic {name!r} is not in {bag.path}: its topics are '
                       + (', '.join(topics) or '(none)'))
    return found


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
            bag = open_bag(args.bag)
            echo(bag, topic_or_error(bag, args.echo), args.limit, sys.stdout)
        elif args.csv is not None:
            bag = open_bag(args.bag)
            topic = topic_or_error(bag, args.csv)
            if args.out is None:
                write_csv(bag, topic, sys.stdout)
            else:
                buf = io.StringIO()          # nothing is written if the bag fails midway
                n = write_csv(bag, topic, buf)
                Path(args.out).write_text(buf.getvalue())
                print(f'hsv-inspect: wrote {n} rows of {topic} to {args.out}', file=sys.stderr)
        else:
            print(format_info(verify(args.bag)))
    except BrokenPipeError:               # `inspect.sh BAG --echo T | head`
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except (BagError, ValueError, OSError) as exc:   # broken bag, malformed message, --out
        return command_error('hsv-inspect', exc)
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
