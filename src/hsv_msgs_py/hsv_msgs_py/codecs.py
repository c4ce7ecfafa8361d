"""CDR encoding of the contract's messages: fixed templates, one message or a whole run at once.

Every loop message has a fixed layout (fixed names, fixed array lengths), so its serialized
bytes (little-endian XCDR1 with the encapsulation header, exactly what rmw_fastrtps_cpp puts on
the wire and a rosbag2 bag stores) are a template with the stamp and the doubles at known
offsets. :meth:`encode` fills one message with a single ``struct.pack`` (about a microsecond,
against ~20 µs for building and serializing an rclpy message); :meth:`encode_many` fills a
whole run's messages from arrays (numpy structured arrays, tens of nanoseconds a message), and
:meth:`decode_many` reads them back. Messages of another shape (a user's controller may name
its joints differently) are decoded one by one by :func:`decode_joint_state` and
:func:`decode_pitch_trajectory`. A test checks that rclpy deserializes every template to the
intended message. The wire format knows no physics: the cores return values, the nodes and
the bag writer encode them here.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

NS_PER_S = 1_000_000_000
_STAMP = struct.Struct('<iI')
_U32 = struct.Struct('<I')

__all__ = ['JointStateCodec', 'PitchTrajectoryCodec', 'ClockCodec', 'StringCodec',
           'decode_joint_state', 'decode_pitch_trajectory', 'stamp_of', 'NS_PER_S']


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


class _Layout:
    """A message template as one ``struct.Struct`` (constant runs as ``Ns`` fields, the stamp and
    the doubles as numbers) and as a numpy dtype for whole arrays of messages."""

    def __init__(self, template: bytes, stamp_offset: int, double_runs: Sequence[tuple[int, int]]
                 ) -> None:
        slots = [(stamp_offset, 'iI')] + [(off, f'{n}d') for off, n in double_runs if n]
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
        self.template = template
        self.size = len(template)
        assert self.struct.size == self.size
        self.stamp_offset = stamp_offset
        self.value_offsets = [off + 8 * i for off, n in double_runs for i in range(n)]
        self.runs = [(off, n) for off, n in double_runs if n]
        names = ['sec', 'nsec'] + [f'v{i}' for i in range(len(self.value_offsets))]
        self.dtype = np.dtype({'names': names,
                               'formats': ['<i4', '<u4'] + ['<f8'] * len(self.value_offsets),
                               'offsets': [stamp_offset, stamp_offset + 4] + self.value_offsets,
                               'itemsize': self.size})
        mask = np.ones(self.size, dtype=bool)
        mask[stamp_offset:stamp_offset + 8] = False
        for off in self.value_offsets:
            mask[off:off + 8] = False
        self._const_mask = mask
        self._const_bytes = np.frombuffer(template, dtype=np.uint8)[mask]

    def encode_many(self, t_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        """(n, size) uint8: the messages of stamps ``t_ns`` with ``values`` (n, k) in order
        (each run of doubles copied as one block: byte-identical to encoding one by one)."""
        n = len(t_ns)
        raw = np.empty((n, self.size), dtype=np.uint8)
        raw[:] = np.frombuffer(self.template, np.uint8)
        sec, nsec = np.divmod(np.asarray(t_ns, dtype=np.int64), NS_PER_S)
        stamp = np.empty((n, 2), dtype='<u4')
        stamp[:, 0] = sec.astype('<i4').view('<u4')
        stamp[:, 1] = nsec
        so = self.stamp_offset
        raw[:, so:so + 8] = stamp.view(np.uint8)
        j = 0
        for off, k in self.runs:
            block = np.ascontiguousarray(np.asarray(values)[:, j:j + k], dtype='<f8')
            raw[:, off:off + 8 * k] = block.view(np.uint8).reshape(n, 8 * k)
            j += k
        return raw

    def decode_many(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(t_ns, values (n, k)) of (n, size) uint8 messages, or None if any message is not of
        this template (other names or lengths)."""
        if raw.ndim != 2 or raw.shape[1] != self.size:
            return None
        if not np.array_equal(raw[:, self._const_mask],
                              np.broadcast_to(self._const_bytes, (raw.shape[0],
                                                                  self._const_bytes.size))):
            return None
        rec = np.ascontiguousarray(raw).view(self.dtype).reshape(-1)
        t_ns = rec['sec'].astype(np.int64) * NS_PER_S + rec['nsec'].astype(np.int64)
        vals = np.stack([rec[f'v{i}'] for i in range(len(self.value_offsets))], axis=1) \
            if self.value_offsets else np.zeros((len(rec), 0))
        return t_ns, vals


class JointStateCodec:
    """sensor_msgs/JointState with fixed names and fixed position/velocity/effort lengths."""

    type_name = 'sensor_msgs/msg/JointState'

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int = 0,
                 n_effort: int = 0) -> None:
        tpl = _CdrTemplate()
        stamp_off = tpl.header()
        tpl.strings(list(names))
        runs = [(tpl.doubles(n), n) for n in (n_position, n_velocity, n_effort)]
        self.layout = _Layout(bytes(tpl.buf), stamp_off, runs)
        self._pack = self.layout.struct.pack
        self._c = self.layout.consts          # constant runs between the variable ones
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

    def encode_many(self, t_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Messages of a whole run: ``values`` (n, positions + velocities + efforts)."""
        return self.layout.encode_many(t_ns, values)

    def decode_many(self, raw: np.ndarray):
        return self.layout.decode_many(raw)


class PitchTrajectoryCodec:
    """trajectory_msgs/JointTrajectory with one joint and one point (position, rate, accel)."""

    type_name = 'trajectory_msgs/msg/JointTrajectory'

    def __init__(self, joint: str) -> None:
        tpl = _CdrTemplate()
        stamp_off = tpl.header()
        tpl.strings([joint])
        tpl.u32(1)                                  # one JointTrajectoryPoint
        runs = [(tpl.doubles(1), 1), (tpl.doubles(1), 1), (tpl.doubles(1), 1)]  # pos, vel, acc
        tpl.doubles(0)                              # effort
        tpl.u32(0)                                  # time_from_start.sec
        tpl.u32(0)                                  # time_from_start.nanosec
        self.layout = _Layout(bytes(tpl.buf), stamp_off, runs)
        self._pack = self.layout.struct.pack
        self._c = self.layout.consts

    def encode(self, t_ns: int, position: float, velocity: float, acceleration: float) -> bytes:
        sec, nsec = divmod(t_ns, NS_PER_S)
        c = self._c
        return self._pack(c[0], sec, nsec, c[1], position, c[2], velocity, c[3], acceleration,
                          c[4])

    def encode_many(self, t_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        return self.layout.encode_many(t_ns, values)

    def decode_many(self, raw: np.ndarray):
        return self.layout.decode_many(raw)


class ClockCodec:
    """rosgraph_msgs/Clock."""

    type_name = 'rosgraph_msgs/msg/Clock'

    def __init__(self) -> None:
        self.layout = _Layout(b'\x00\x01\x00\x00' + bytes(8), 4, [])
        self._struct = struct.Struct('<4siI')

    def encode(self, t_ns: int) -> bytes:
        sec, nsec = divmod(t_ns, NS_PER_S)
        return self._struct.pack(b'\x00\x01\x00\x00', sec, nsec)

    def encode_many(self, t_ns: np.ndarray, values: np.ndarray | None = None) -> np.ndarray:
        return self.layout.encode_many(t_ns, np.zeros((len(t_ns), 0)))

    def decode_many(self, raw: np.ndarray):
        return self.layout.decode_many(raw)


class StringCodec:
    """std_msgs/String."""

    type_name = 'std_msgs/msg/String'

    def encode(self, text: str) -> bytes:
        data = text.encode() + b'\x00'
        return b'\x00\x01\x00\x00' + _U32.pack(len(data)) + data

    def decode(self, raw: bytes) -> str:
        r = _CdrReader(raw)
        return r.string()


def stamp_of(raw: bytes) -> int:
    """Stamp in ns of a serialized message whose first field is a Time (Header or Clock)."""
    sec, nsec = _STAMP.unpack_from(raw, 4)
    return sec * NS_PER_S + nsec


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
        if n < 1 or self.pos + n > len(self.buf):
            raise ValueError('string runs past the end of the message')
        text = self.buf[self.pos:self.pos + n - 1].decode()
        self.pos += n
        return text

    def strings(self) -> list[str]:
        n = self.u32()
        if n > len(self.buf):
            raise ValueError('sequence length exceeds the message')
        return [self.string() for _ in range(n)]

    def doubles(self) -> tuple[float, ...]:
        n = self.u32()
        if not n:
            return ()
        self._align(8)
        if self.pos + 8 * n > len(self.buf):
            raise ValueError('sequence runs past the end of the message')
        values = struct.unpack_from(f'<{n}d', self.buf, self.pos)
        self.pos += 8 * n
        return values

    def header(self) -> int:
        sec, nsec = _STAMP.unpack_from(self.buf, self.pos)
        self.pos += 8
        self.string()  # frame_id
        return sec * NS_PER_S + nsec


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
    if not (pos and vel and acc):
        raise ValueError('trajectory point without position, velocity and acceleration')
    return t_ns, (pos[0], vel[0], acc[0])
