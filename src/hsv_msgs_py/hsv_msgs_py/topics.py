"""The topic contract of the HSV pitch loop: names, standard message types, QoS, conversions.

Declared once, here; every node, the offline runner, the recorder and the bag tools use it.
This module imports no rclpy at import time (QoS profiles are built by :func:`qos_profile`).

Conventions on the wire
-----------------------
* SI units and radians. The pitch-plane convention of the paper (pitch φ, flight-path θ,
  α = φ − θ, positive nose-up; positive fin deflection gives a nose-up moment) is an aerospace
  convention, not REP-103's body frame; ``frame_id`` is empty on every message.
* Every loop message carries ``header.stamp`` = the simulated time of the sample it belongs to:
  ``t_k = k · T`` as an exact integer number of nanoseconds (:func:`stamp_ns`).
* Named vectors: a ``sensor_msgs/JointState`` whose ``name[i]`` is a field name with its unit
  suffix and ``position[i]`` its value (``velocity``/``effort`` empty) carries records that have
  no better standard type (true state, ESO estimate, controller internals). It is the one
  standard message with a header and named float64 fields.

Encoding
--------
Publishers send pre-serialized CDR built from a fixed per-topic template (:class:`JointStateCodec`
and friends): the same bytes come from the node graph and the offline runner, and encoding costs
about a microsecond instead of ~20 µs for building and serializing an rclpy message. A test checks
that rclpy deserializes every template to the intended message.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Sequence

NS_PER_S = 1_000_000_000

# --------------------------------------------------------------------------------------------
# Time


def stamp_ns(step: int, sample_time_ns: int) -> int:
    """Stamp of sample ``step``: exactly ``step * T`` in integer nanoseconds."""
    return step * sample_time_ns


def seconds(t_ns: int) -> float:
    """The one conversion from a stamp to seconds used by every node and the offline runner."""
    return t_ns / NS_PER_S


def sample_time_ns(sample_rate_hz: float) -> int:
    """Sample period in integer nanoseconds; the rate must divide 1e9 ns exactly."""
    period = round(NS_PER_S / sample_rate_hz)
    if period <= 0 or abs(period * sample_rate_hz - NS_PER_S) > 1e-3:
        raise ValueError(f'sample_rate_hz = {sample_rate_hz!r} does not give a whole number of '
                         'nanoseconds per sample: allowed rates divide 1e9 ns (e.g. 50, 100, 200)')
    return period


def check_timing(sample_rate_hz: float, duration_s: float | None = None) -> None:
    """Config check shared by the scenario and every node: the rate divides 1e9 ns and the run
    holds at least two samples. Raises :class:`hsv_msgs_py.config.ConfigError` (one line)."""
    from hsv_msgs_py.config import ConfigError

    try:
        period = sample_time_ns(sample_rate_hz)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if duration_s is not None and round(duration_s * NS_PER_S / period) < 1:
        raise ConfigError(f'duration_s = {duration_s!r} is shorter than one sample at '
                          f'{sample_rate_hz:g} Hz: allowed >= {period / NS_PER_S:g} s')


# --------------------------------------------------------------------------------------------
# CDR templates (little-endian XCDR1, as rmw_fastrtps_cpp writes them)


class _CdrTemplate:
    """Builds a message's bytes once, remembering where the variable numbers go."""

    def __init__(self) -> None:
        self.buf = bytearray(b'\x00\x01\x00\x00')  # encapsulation: CDR little-endian

    def _align(self, n: int) -> None:
        self.buf += b'\x00' * ((-(len(self.buf) - 4)) % n)

    def u32(self, value: int) -> int:
        self._align(4)
        off = len(self.buf)
        self.buf += struct.pack('<I', value)
        return off

    def string(self, text: str) -> None:
        data = text.encode() + b'\x00'
        self.u32(len(data))
        self.buf += data

    def strings(self, texts: Sequence[str]) -> None:
        self.u32(len(texts))
        for t in texts:
            self.string(t)

    def doubles(self, n: int) -> int:
        """A sequence<double> of ``n`` placeholders; returns the offset of the first one."""
        self.u32(n)
        if n:
            self._align(8)
        off = len(self.buf)
        self.buf += b'\x00' * (8 * n)
        return off

    def header(self, frame_id: str = '') -> int:
        """std_msgs/Header; returns the offset of the stamp."""
        off = self.u32(0)        # builtin_interfaces/Time.sec (int32)
        self.u32(0)              # .nanosec (uint32)
        self.string(frame_id)
        return off


_STAMP = struct.Struct('<iI')


class _Layout:
    """A message template as one ``struct.Struct``: constant runs as ``Ns`` fields, variable
    runs (the stamp, the doubles) as numbers, so encoding is a single ``pack`` call."""

    def __init__(self, template: bytes, slots: Sequence[tuple[int, str]]) -> None:
        fmt, consts, pos = ['<'], [], 0
        for off, code in sorted(slots):
            fmt.append(f'{off - pos}s')
            consts.append(template[pos:off])
            fmt.append(code)
            pos = off + struct.calcsize('<' + code)
        fmt.append(f'{len(template) - pos}s')
        consts.append(template[pos:])
        self.struct = struct.Struct(''.join(fmt))
        self.consts = consts
        assert self.struct.size == len(template)


class JointStateCodec:
    """sensor_msgs/JointState with fixed names and fixed position/velocity/effort lengths."""

    type_name = 'sensor_msgs/msg/JointState'

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int = 0,
                 n_effort: int = 0) -> None:
        tpl = _CdrTemplate()
        stamp_off = tpl.header()
        tpl.strings(list(names))
        slots = [(stamp_off, 'iI')]
        for n in (n_position, n_velocity, n_effort):
            off = tpl.doubles(n)
            if n:
                slots.append((off, f'{n}d'))
        layout = _Layout(bytes(tpl.buf), slots)
        self._pack = layout.struct.pack
        self._c = layout.consts          # constant runs between the variable ones
        self._sizes = (n_position, n_velocity, n_effort)
        self.names = tuple(names)

    def encode(self, t_ns: int, position: Sequence[float], velocity: Sequence[float] = (),
               effort: Sequence[float] = ()) -> bytes:
        sec, nsec = divmod(t_ns, NS_PER_S)
        c = self._c
        if len(c) == 3:                  # position only (named vectors, fin command)
            return self._pack(c[0], sec, nsec, c[1], *position, c[2])
        args = [c[0], sec, nsec]
        i = 1
        for n, values in zip(self._sizes, (position, velocity, effort)):
            if n:
                args.append(c[i])
                args.extend(values)
                i += 1
        args.append(c[i])
        return self._pack(*args)


class PitchTrajectoryCodec:
    """trajectory_msgs/JointTrajectory with one joint and one point (position, rate, accel)."""

    type_name = 'trajectory_msgs/msg/JointTrajectory'

    def __init__(self, joint: str) -> None:
        tpl = _CdrTemplate()
        stamp_off = tpl.header()
        tpl.strings([joint])
        tpl.u32(1)                                  # one JointTrajectoryPoint
        offs = (tpl.doubles(1), tpl.doubles(1), tpl.doubles(1))  # pos, vel, acc
        tpl.doubles(0)                              # effort
        tpl.u32(0)                                  # time_from_start.sec
        tpl.u32(0)                                  # time_from_start.nanosec
        layout = _Layout(bytes(tpl.buf), [(stamp_off, 'iI')] + [(o, 'd') for o in offs])
        self._pack = layout.struct.pack
        self._c = layout.consts

    def encode(self, t_ns: int, position: float, velocity: float, acceleration: float) -> bytes:
        sec, nsec = divmod(t_ns, NS_PER_S)
        c = self._c
        return self._pack(c[0], sec, nsec, c[1], position, c[2], velocity, c[3], acceleration,
                          c[4])


class ClockCodec:
    """rosgraph_msgs/Clock."""

    type_name = 'rosgraph_msgs/msg/Clock'
    _STRUCT = struct.Struct('<4siI')

    def encode(self, t_ns: int) -> bytes:
        sec, nsec = divmod(t_ns, NS_PER_S)
        return self._STRUCT.pack(b'\x00\x01\x00\x00', sec, nsec)


def stamp_of(raw: bytes) -> int:
    """Stamp in ns of a serialized message whose first field is a Time (Header or Clock)."""
    sec, nsec = _STAMP.unpack_from(raw, 4)
    return sec * NS_PER_S + nsec


# --------------------------------------------------------------------------------------------
# The topics

QOS_LOOP = 'loop'      # RELIABLE, KEEP_ALL, VOLATILE: lock-step loop data, nothing may drop
QOS_CLOCK = 'clock'    # RELIABLE, KEEP_ALL, VOLATILE: /clock; best-effort readers match too
QOS_LATCHED = 'latched'  # RELIABLE, KEEP_LAST 16, TRANSIENT_LOCAL: readiness announcements


@dataclass(frozen=True)
class Topic:
    """One topic of the contract (``fields`` = joint or named-vector field names)."""

    name: str
    type_name: str
    qos: str
    publisher: str
    subscribers: tuple[str, ...]
    fields: tuple[str, ...]
    doc: str
    on_loop: bool = True


PITCH_JOINT = 'pitch'
FIN_JOINT = 'elevator'

TRUE_STATE_FIELDS = (
    'speed_mps', 'flight_path_rad', 'altitude_m', 'pitch_rate_radps', 'pitch_rad', 'alpha_rad',
    'dynamic_pressure_pa', 'mach', 'disturbance_moment_nm', 'pitch_accel_radps2',
    'lumped_disturbance_radps2', 'fin_applied_rad', 'b0_radps2',
)
ESTIMATE_FIELDS = ('x1_hat_rad', 'x2_hat_radps', 'f_hat_radps2', 'b0_radps2')

CLOCK = Topic('/clock', ClockCodec.type_name, QOS_CLOCK, 'plant',
              ('recorder', 'every node (use_sim_time)'), (),
              "simulated time t_k; ticks once per sample, right after the sample's data",
              on_loop=False)
MEASURED = Topic(
    'hsv/measured', JointStateCodec.type_name, QOS_LOOP, 'plant',
    ('eso', 'reference', 'controller', 'recorder'), (PITCH_JOINT, FIN_JOINT),
    'sensors at t_k: position = [pitch φ rad, applied fin σ(δ)δ rad over [t_k−1, t_k]]; '
    'velocity = [pitch rate ω rad/s, fin rate rad/s]')
TRUE_STATE = Topic(
    'hsv/true_state', JointStateCodec.type_name, QOS_LOOP, 'plant', ('eso', 'recorder'),
    TRUE_STATE_FIELDS,
    'named vector: full true state at t_k, incl. the true lumped disturbance f of eq. (7)-(8) '
    'as the ESO with input gain b0 sees it (left limit at t_k)')
REFERENCE = Topic(
    'hsv/reference', PitchTrajectoryCodec.type_name, QOS_LOOP, 'reference',
    ('controller', 'recorder'), (PITCH_JOINT,),
    'reference at t_k (sent while sample k−1 runs: it depends on time only), one point: '
    'positions [φ_r rad], velocities [φ̇_r rad/s], accelerations [φ̈_r rad/s²]')
ESTIMATE = Topic(
    'hsv/eso/estimate', JointStateCodec.type_name, QOS_LOOP, 'eso', ('controller', 'recorder'),
    ESTIMATE_FIELDS,
    'named vector: ESO (eq. 15) estimates x̂1 ≈ φ, x̂2 ≈ ω, f̂ = x̂3 ≈ f at t_k, and the input '
    'gain b0 (= a4) the observer used')
FIN_CMD = Topic(
    'hsv/fin_cmd', JointStateCodec.type_name, QOS_LOOP, 'controller', ('plant', 'recorder'),
    (FIN_JOINT,),
    'fin command δ_z for [t_k, t_k+1]: position = [δ rad], unsaturated (the plant applies '
    'σ(δ)δ, eq. 9)')
INTERNALS = Topic(
    'hsv/controller/internals', JointStateCodec.type_name, QOS_LOOP, 'controller',
    ('recorder',), (),
    'named vector: control-law internals at t_k (fields depend on the law, see '
    'hsv_controller)', on_loop=False)
READY = Topic('hsv/run/ready', 'std_msgs/msg/String', QOS_LATCHED, 'every node', ('plant',),
              (), "the node's role (reference, eso, controller, recorder), published once all "
              "of its endpoints are matched; the plant starts when every role is in",
              on_loop=False)

RECORDED = (CLOCK, MEASURED, TRUE_STATE, REFERENCE, ESTIMATE, FIN_CMD, INTERNALS)
LOOP = tuple(t for t in RECORDED if t.on_loop)
BY_NAME = {t.name: t for t in RECORDED}

MEASURED_CODEC = JointStateCodec(MEASURED.fields, 2, 2)
TRUE_STATE_CODEC = JointStateCodec(TRUE_STATE_FIELDS, len(TRUE_STATE_FIELDS))
ESTIMATE_CODEC = JointStateCodec(ESTIMATE_FIELDS, len(ESTIMATE_FIELDS))
FIN_CMD_CODEC = JointStateCodec(FIN_CMD.fields, 1)
REFERENCE_CODEC = PitchTrajectoryCodec(PITCH_JOINT)
CLOCK_CODEC = ClockCodec()


def qos_profile(kind: str) -> Any:
    """The rclpy QoSProfile for a contract QoS name (imports rclpy lazily)."""
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

    if kind == QOS_LOOP:
        return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    if kind == QOS_CLOCK:
        # KEEP_ALL like the loop: the recorder may lag the loop by many samples and must still
        # get every tick; rclpy's best-effort time-source readers match a reliable writer.
        return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    if kind == QOS_LATCHED:
        # Depth 16, not 1: a reader's KEEP_LAST history is shared by all writers of the topic,
        # so with depth 1 ready messages of several nodes arriving together overwrite each
        # other and the plant would wait forever for the ones it lost.
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=16,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    raise ValueError(f'unknown QoS kind {kind!r}: allowed {QOS_LOOP}, {QOS_CLOCK}, {QOS_LATCHED}')


def message_class(type_name: str) -> Any:
    """The rclpy message class for 'pkg/msg/Name' (imports lazily)."""
    import importlib

    pkg, _, cls = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), cls)


class _CdrReader:
    """Minimal little-endian CDR reader for the contract's message shapes (any lengths)."""

    __slots__ = ('buf', 'pos')

    def __init__(self, raw: bytes) -> None:
        if len(raw) < 4 or raw[1] != 1:
            raise ValueError('not little-endian CDR')
        self.buf = raw
        self.pos = 4

    def _align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u32(self) -> int:
        self._align(4)
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return v

    def string(self) -> str:
        n = self.u32()
        text = self.buf[self.pos:self.pos + n - 1].decode()
        self.pos += n
        return text

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.u32())]

    def doubles(self) -> tuple[float, ...]:
        n = self.u32()
        if not n:
            return ()
        self._align(8)
        values = struct.unpack_from(f'<{n}d', self.buf, self.pos)
        self.pos += 8 * n
        return values

    def header(self) -> int:
        sec, nsec = _STAMP.unpack_from(self.buf, self.pos)
        self.pos += 8
        self.string()  # frame_id
        return sec * NS_PER_S + nsec


_U32 = struct.Struct('<I')


def decode_joint_state(raw: bytes) -> tuple[int, list[str], tuple[float, ...],
                                             tuple[float, ...], tuple[float, ...]]:
    """(stamp ns, name, position, velocity, effort) of a serialized sensor_msgs/JointState."""
    r = _CdrReader(raw)
    t_ns = r.header()
    return t_ns, r.strings(), r.doubles(), r.doubles(), r.doubles()


def decode_pitch_trajectory(raw: bytes) -> tuple[int, tuple[float, float, float]]:
    """(stamp ns, (φ_r, φ̇_r, φ̈_r)) of a serialized one-point trajectory_msgs/JointTrajectory."""
    r = _CdrReader(raw)
    t_ns = r.header()
    r.strings()
    if r.u32() < 1:
        raise ValueError('trajectory without points')
    pos, vel, acc = r.doubles(), r.doubles(), r.doubles()
    return t_ns, (pos[0], vel[0], acc[0])


# --------------------------------------------------------------------------------------------
# Decoding (works on rclpy and rosbags message objects alike: same field names)


class LoopDataError(ValueError):
    """A loop message is malformed or carries a non-finite value (names topic, field, step)."""


def msg_stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def _finite(topic: str, field: str, value: float, t_ns: int) -> float:
    if not math.isfinite(value):
        raise LoopDataError(f'non-finite value on {topic}: {field} = {float(value)!r} at '
                            f't = {seconds(t_ns):.6f} s')
    return float(value)


def named_values(topic: Topic, msg: Any, fields: Sequence[str] | None = None) -> dict[str, float]:
    """Fields of a named-vector JointState as a dict, checked finite."""
    t_ns = msg_stamp_ns(msg)
    names = list(msg.name)
    values = list(msg.position)
    if len(names) != len(values):
        raise LoopDataError(f'malformed {topic.name} at t = {seconds(t_ns):.6f} s: '
                            f'{len(names)} names but {len(values)} positions')
    out = {n: _finite(topic.name, n, v, t_ns) for n, v in zip(names, values)}
    for f in (fields if fields is not None else topic.fields):
        if f not in out:
            raise LoopDataError(f'malformed {topic.name} at t = {seconds(t_ns):.6f} s: '
                                f'field {f} missing (have {", ".join(names)})')
    return out


def joint_value(topic: Topic, msg: Any, joint: str, array: str = 'position') -> float:
    """``msg.<array>[index of joint]`` of a JointState, checked present and finite."""
    t_ns = msg_stamp_ns(msg)
    names = list(msg.name)
    values = getattr(msg, array)
    try:
        value = values[names.index(joint)]
    except (ValueError, IndexError):
        raise LoopDataError(f'malformed {topic.name} at t = {seconds(t_ns):.6f} s: no '
                            f'{array} for joint {joint!r} (names {names})') from None
    return _finite(topic.name, f'{array}[{joint}]', value, t_ns)


def reference_values(msg: Any) -> tuple[float, float, float]:
    """(φ_r, φ̇_r, φ̈_r) of a reference message, checked finite."""
    t_ns = msg_stamp_ns(msg)
    try:
        point = msg.points[0]
        vals = (point.positions[0], point.velocities[0], point.accelerations[0])
    except IndexError:
        raise LoopDataError(f'malformed {REFERENCE.name} at t = {seconds(t_ns):.6f} s: '
                            'need one point with positions, velocities, accelerations') from None
    names = ('positions[0]', 'velocities[0]', 'accelerations[0]')
    return tuple(_finite(REFERENCE.name, n, v, t_ns) for n, v in zip(names, vals))  # type: ignore


# Fast paths for the nodes: decode serialized loop messages (raw=True subscriptions) directly.


def _pick(topic: Topic, t_ns: int, names: Sequence[str], values: Sequence[float],
          wanted: Sequence[str], array: str) -> tuple[float, ...]:
    try:
        picked = [values[names.index(w)] for w in wanted]
    except (ValueError, IndexError):
        raise LoopDataError(f'malformed {topic.name} at t = {seconds(t_ns):.6f} s: need '
                            f'{array} for {", ".join(wanted)} (names {list(names)})') from None
    return tuple(_finite(topic.name, f'{array}[{w}]', v, t_ns) for w, v in zip(wanted, picked))


def _decode(topic: Topic, raw: bytes, fn: Any) -> Any:
    try:
        return fn(raw)
    except (ValueError, struct.error, IndexError, UnicodeDecodeError) as exc:
        raise LoopDataError(f'malformed {topic.name} message: {exc}') from None


def measured_from_raw(raw: bytes) -> tuple[int, float, float, float, float]:
    """(t_ns, pitch φ, pitch rate ω, applied fin, fin rate) of ``hsv/measured``, checked."""
    t_ns, names, pos, vel, _ = _decode(MEASURED, raw, decode_joint_state)
    phi, fin = _pick(MEASURED, t_ns, names, pos, (PITCH_JOINT, FIN_JOINT), 'position')
    rate, fin_rate = _pick(MEASURED, t_ns, names, vel, (PITCH_JOINT, FIN_JOINT), 'velocity')
    return t_ns, phi, rate, fin, fin_rate


def fin_cmd_from_raw(raw: bytes) -> tuple[int, float]:
    """(t_ns, δ command) of ``hsv/fin_cmd``, checked."""
    t_ns, names, pos, _, _ = _decode(FIN_CMD, raw, decode_joint_state)
    return t_ns, _pick(FIN_CMD, t_ns, names, pos, (FIN_JOINT,), 'position')[0]


def named_from_raw(topic: Topic, raw: bytes, fields: Sequence[str]) -> tuple[int, tuple[float, ...]]:
    """(t_ns, values of ``fields`` in that order) of a named-vector topic, checked."""
    t_ns, names, pos, _, _ = _decode(topic, raw, decode_joint_state)
    return t_ns, _pick(topic, t_ns, names, pos, fields, 'position')


def reference_from_raw(raw: bytes) -> tuple[int, tuple[float, float, float]]:
    """(t_ns, (φ_r, φ̇_r, φ̈_r)) of ``hsv/reference``, checked."""
    t_ns, ref = _decode(REFERENCE, raw, decode_pitch_trajectory)
    names = ('positions[0]', 'velocities[0]', 'accelerations[0]')
    return t_ns, tuple(_finite(REFERENCE.name, n, v, t_ns) for n, v in zip(names, ref))


def topic_table_markdown() -> str:
    """The README's topic table, generated from the contract."""
    rows = ['| topic | type | QoS | publisher | subscribers | content (SI, rad) |',
            '|---|---|---|---|---|---|']
    for t in RECORDED + (READY,):
        rows.append(f'| `{t.name}` | `{t.type_name}` | {t.qos} | {t.publisher} | '
                    f'{", ".join(t.subscribers)} | {t.doc}'
                    + (f'; fields: {", ".join(t.fields)}' if t.fields and t.type_name.endswith(
                        'JointState') and len(t.fields) > 2 else '') + ' |')
    return '\n'.join(rows)


if __name__ == '__main__':
    print(topic_table_markdown())
