"""The messages of a run bag as plain data: decoding with the contract's own decoders (no second
one), ``--echo`` as YAML and ``--csv`` export (the CSV columns are given in :mod:`hsv_bag.inspect`),
exact stamps and topic matching. ROS-free.
"""
from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from typing import Any, TextIO

import yaml

from hsv_bag.rosbag2 import Bag, BagError
from hsv_msgs_py import topics as T
from hsv_msgs_py.codecs import decode_joint_state, decode_pitch_trajectory, stamp_of

__all__ = ['NAMED_VECTOR_TOPICS', 'format_ns', 'match_topic', 'message_fields', 'format_message',
           'csv_row', 'write_csv', 'echo', 'topic_or_error', 'internals_units']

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


def internals_units(custom_data: Mapping[str, str]) -> dict[str, str]:
    """The unit of each field of ``hsv/controller/internals``, as the run info records it (the
    law's declared (name, unit) pairs); {} when it records none (an external controller node,
    or a bag written before units were recorded)."""
    from hsv_bag.runbag import RUN_KEY
    try:
        info = yaml.safe_load(custom_data.get(RUN_KEY, '') or '')
    except yaml.YAMLError:
        return {}
    units = info.get('internals') if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in units.items()} if isinstance(units, dict) else {}


def format_message(topic: str, index: int, bag_ns: int, fields: dict[str, Any],
                   units: Mapping[str, str] | None = None) -> str:
    """One YAML document: a comment line with topic, index and stamp, the fields, and for a
    JointState its values by name (as comments, with the unit of each name in ``units``)."""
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
            unit = (units or {}).get(n)
            lines.append(f'#   {n:<{width}}  {vals}' + (f'  [{unit}]' if unit else ''))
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
    limit is an error, not a partial listing). The controller's internals are shown with
    their units (:func:`internals_units`)."""
    contract = T.contract_topic(topic)
    units = internals_units(bag.custom_data) if contract is T.INTERNALS else {}
    docs = []
    for i, (_topic, bag_ns, raw) in enumerate(bag.iter_raw([topic])):
        if limit is not None and i >= limit:
            break
        docs.append(format_message(topic, i, bag_ns, _decoded(bag, topic, raw), units))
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
