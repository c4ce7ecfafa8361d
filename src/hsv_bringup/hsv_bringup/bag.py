"""Run bags: rosbag2 (version 9, MCAP) written and read with rosbags.

A run bag holds every topic of :data:`hsv_msgs_py.topics.RECORDED`, each message stamped in the
bag with its header stamp (simulated time), so offline and node-graph bags of the same scenario
are comparable message by message, and the scenario that produced it (YAML) in the bag's
``custom_data`` under :data:`SCENARIO_KEY`. Written by the offline runner and by the recorder node.
"""
from __future__ import annotations

import dataclasses
import struct
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from hsv_msgs_py import topics as T

SCENARIO_KEY = 'hsv.scenario'      # custom_data: scenario YAML
RUN_KEY = 'hsv.run'                # custom_data: run info YAML (controller, law, source)


class BagError(ValueError):
    """A bag is missing, unreadable, truncated or not a run bag (one-line message)."""


def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


# An MCAP Message record: opcode 0x05, record length, channel id, sequence, log and publish time.
_MCAP_MESSAGE = struct.Struct('<BQHIQQ')
_MCAP_MESSAGE_FIXED = 22        # bytes of the record body before the payload
_MCAP_CHUNK_BYTES = 2 ** 20     # rosbags' McapWriter closes a chunk past this size


class RunBagWriter:
    """Write a run bag; always closed (readable) on exit of the ``with`` block.

    ``write`` and ``write_sample`` (all messages of one stamp) append to rosbags' MCAP chunk
    directly, doing exactly what rosbags 0.11's ``Writer.write`` + ``McapWriter.write`` do (tests
    check the files are byte-identical) with one ``struct.pack`` a message instead of a dozen
    small writes: about 5 µs a message alone, 3 µs within a sample, instead of ~25 µs. Any other
    storage or version goes through the public ``Writer.write``.
    """

    def __init__(self, path: Path | str, custom_data: Mapping[str, str],
                 topics: tuple[T.Topic, ...] = T.RECORDED, fast_append: bool = True) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'bag path {self.path} exists already: choose a new output path')
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        ts = typestore()
        self._conns = {t.name: self._writer.add_connection(t.name, t.type_name, typestore=ts)
                       for t in topics}
        for key, value in custom_data.items():
            self._writer.set_custom_data(key, value)
        self.count = 0
        storage = getattr(self._writer, 'storage', None)
        fast = (type(storage).__name__ == 'McapWriter' and hasattr(storage, 'chunk')
                and hasattr(self._writer, 'min_timestamp') and fast_append)
        self.write = self._append if fast else self._write   # type: ignore[method-assign]
        self.write_sample = (self._append_sample if fast     # type: ignore[method-assign]
                             else self._write_sample)
        self._storage = storage
        self._cids = {name: conn.id for name, conn in self._conns.items()}

    def _write(self, topic: str, t_ns: int, raw: bytes) -> None:
        self._writer.write(self._conns[topic], t_ns, raw)
        self.count += 1

    def _write_sample(self, t_ns: int, items: Sequence[tuple[str, bytes]]) -> None:
        for topic, raw in items:
            self._write(topic, t_ns, raw)

    def _append_sample(self, t_ns: int, items: Sequence[tuple[str, bytes]]) -> None:
        """``write(topic, t_ns, raw)`` for each item, in order, with one buffer write.

        The same bytes as the single writes (chunks still close at the same message), in about
        a third of the time: the time bounds are updated once and the records are joined.
        """
        st = self._storage
        w = self._writer
        if t_ns < st.message_start_time:
            st.message_start_time = t_ns
        if t_ns > st.message_end_time:
            st.message_end_time = t_ns
        if t_ns < w.min_timestamp:
            w.min_timestamp = t_ns
        if t_ns > w.max_timestamp:
            w.max_timestamp = t_ns
        stats, counts, cids, pack = st.channel_stats, w.counts, self._cids, _MCAP_MESSAGE.pack
        chunk = None
        for topic, raw in items:
            if chunk is None:               # first item, or the previous one closed the chunk
                chunk = st.chunk
                if t_ns < chunk.message_start_time:
                    chunk.message_start_time = t_ns
                if t_ns > chunk.message_end_time:
                    chunk.message_end_time = t_ns
                bio, msgs = chunk.bio, chunk.msgs
                offset = bio.tell()
                parts: list[bytes] = []
            cid = cids[topic]
            stats[cid] += 1
            counts[cid] += 1
            msgs[cid].append((t_ns, offset))
            parts.append(pack(0x05, _MCAP_MESSAGE_FIXED + len(raw), cid, 0, t_ns, t_ns))
            parts.append(raw)
            offset += _MCAP_MESSAGE.size + len(raw)
            if offset > _MCAP_CHUNK_BYTES:
                bio.write(b''.join(parts))
                st.close_chunk()
                chunk = None
        if chunk is not None:
            bio.write(b''.join(parts))
        self.count += len(items)

    def _append(self, topic: str, t_ns: int, raw: bytes) -> None:
        self._append_sample(t_ns, ((topic, raw),))

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> 'RunBagWriter':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Reading


@dataclasses.dataclass(frozen=True)
class RunData:
    """A run bag as arrays on the sample grid (SI, rad). ``t_s`` is the sample time vector."""

    path: Path
    custom_data: dict[str, str]
    t_s: np.ndarray
    reference: dict[str, np.ndarray]      # phi_r_rad, phi_r_dot_radps, phi_r_ddot_radps2
    measured: dict[str, np.ndarray]       # pitch_rad, pitch_rate_radps, fin_applied_rad, ...
    true_state: dict[str, np.ndarray]     # TRUE_STATE_FIELDS
    estimate: dict[str, np.ndarray]       # ESTIMATE_FIELDS
    fin_cmd_rad: np.ndarray
    internals: dict[str, np.ndarray]      # law-dependent
    counts: dict[str, int]


def open_reader(path: Path | str) -> Any:
    from rosbags.rosbag2 import Reader

    p = Path(path)
    if not p.exists():
        raise BagError(f'bag {p} does not exist')
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # rosbags raises several types for broken bags
        raise BagError(f'bag {p} is not a readable rosbag2 bag: {exc}') from None
    return reader


def custom_data_of(path: Path | str) -> dict[str, str]:
    """The bag's ``custom_data`` (rosbags' Reader does not expose it; read metadata.yaml)."""
    import yaml

    meta_path = Path(path) / 'metadata.yaml'
    try:
        meta = yaml.safe_load(meta_path.read_text()) or {}
        info = meta.get('rosbag2_bagfile_information', {}) or {}
        return {str(k): str(v) for k, v in (info.get('custom_data', {}) or {}).items()}
    except (OSError, yaml.YAMLError, AttributeError):
        return {}


def iter_messages(path: Path | str, topics: tuple[str, ...] | None = None
                  ) -> Iterator[tuple[str, int, Any]]:
    """(topic, bag time ns, deserialized message) in bag order (rosbags' typestore)."""
    ts = typestore()
    types = {c.topic: c.msgtype for c in _connections(path)}
    for topic, t_ns, raw in iter_raw(path, topics):
        try:
            msg = ts.deserialize_cdr(raw, types[topic])
        except Exception as exc:
            raise BagError(f'bag {path}: malformed {topic} message at {t_ns} ns: {exc}') from None
        yield topic, t_ns, msg


def _connections(path: Path | str) -> list[Any]:
    reader = open_reader(path)
    try:
        return list(reader.connections)
    finally:
        reader.close()


def iter_raw(path: Path | str, topics: tuple[str, ...] | None = None
             ) -> Iterator[tuple[str, int, bytes]]:
    """(topic, bag time ns, serialized message) in bag order, with clear errors."""
    reader = open_reader(path)
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, t_ns, raw in reader.messages(connections=conns):
            yield conn.topic, t_ns, raw
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f'bag {path} is truncated or corrupt: {exc}') from None
    finally:
        reader.close()


def _named(rows: list[tuple[int, list[str], tuple[float, ...]]], index: dict[int, int],
           n: int) -> dict[str, np.ndarray]:
    """Named-vector rows (stamp, names, values) onto the sample grid (NaN where missing)."""
    out: dict[str, np.ndarray] = {}
    for t_ns, names, values in rows:
        k = index.get(t_ns)
        if k is None:
            continue
        for name, v in zip(names, values):
            arr = out.get(name)
            if arr is None:
                arr = out[name] = np.full(n, np.nan)
            arr[k] = v
    return out


def load_run(path: Path | str) -> RunData:
    """Read a run bag into arrays; a bag missing run topics gets an error naming them."""
    custom = custom_data_of(path)
    present = {c.topic for c in _connections(path)}
    required = [t.name for t in (T.MEASURED, T.TRUE_STATE, T.REFERENCE, T.ESTIMATE, T.FIN_CMD)]
    missing = [t for t in required if t not in present]
    if missing:
        raise BagError(f'{path} is not a run bag: missing topics {", ".join(missing)}')
    rows: dict[str, list] = {t: [] for t in required + [T.INTERNALS.name]}
    try:
        for topic, _t, raw in iter_raw(path, tuple(rows)):
            if topic == T.REFERENCE.name:
                t_ns, ref = T.decode_pitch_trajectory(raw)
                rows[topic].append((t_ns, ['phi_r_rad', 'phi_r_dot_radps',
                                           'phi_r_ddot_radps2'], ref))
                continue
            t_ns, names, pos, vel, _eff = T.decode_joint_state(raw)
            if topic == T.MEASURED.name:
                names = [f'{n}.position' for n in names] + [f'{n}.velocity' for n in names]
                pos = pos + vel
            elif topic == T.FIN_CMD.name:
                names = [f'{n}.position' for n in names]
            rows[topic].append((t_ns, names, pos))
    except (ValueError, struct.error, IndexError, UnicodeDecodeError) as exc:
        raise BagError(f'bag {path} holds a malformed message: {exc}') from None
    stamps = sorted({r[0] for r in rows[T.MEASURED.name]})
    if len(stamps) < 2:
        raise BagError(f'{path} holds fewer than two samples: not a usable run bag')
    index = {s: i for i, s in enumerate(stamps)}
    n = len(stamps)
    grid = {topic: _named(r, index, n) for topic, r in rows.items()}
    meas = grid[T.MEASURED.name]
    nan = np.full(n, np.nan)
    p, f = T.PITCH_JOINT, T.FIN_JOINT
    return RunData(
        path=Path(path), custom_data=custom,
        t_s=np.array(stamps, dtype=np.int64) / T.NS_PER_S,
        reference=grid[T.REFERENCE.name],
        measured={'pitch_rad': meas.get(f'{p}.position', nan),
                  'pitch_rate_radps': meas.get(f'{p}.velocity', nan),
                  'fin_applied_rad': meas.get(f'{f}.position', nan),
                  'fin_rate_radps': meas.get(f'{f}.velocity', nan)},
        true_state=grid[T.TRUE_STATE.name],
        estimate=grid[T.ESTIMATE.name],
        fin_cmd_rad=grid[T.FIN_CMD.name].get(f'{f}.position', nan),
        internals=grid[T.INTERNALS.name],
        counts={t: len(r) for t, r in rows.items()} | {'sample_time_ns': stamps[1] - stamps[0]},
    )
