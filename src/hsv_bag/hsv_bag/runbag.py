"""Run bags: the contract's topics as rosbag2 bags, written sample by sample or a whole run at
once, and read back onto the sample grid.

Every message is stamped in the bag (log and publish time) with its header stamp, the
simulated time of its sample, and written in log-time order: a sample's messages together, in
the contract's topic order (:data:`hsv_msgs_py.topics.RECORDED`), whichever process wrote them.
A chunk holds one second of simulated time (:data:`CHUNK_PERIOD_NS`), so a killed recorder
loses at most that. The offline runner and the recorder therefore write the same bytes for
the same run. ``custom_data`` holds the fully resolved scenario (:data:`SCENARIO_KEY`, YAML),
the run description (:data:`RUN_KEY`) and every node's ROS parameters (:data:`PARAMS_KEY`).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hsv_bag.mcap_format import MESSAGE_FIXED, MESSAGE_HEADER, OP_MESSAGE
from hsv_bag.rosbag2 import Bag, BagError, BagTopic, BagWriter, open_bag
from hsv_msgs_py import topics as T
from hsv_msgs_py.codecs import decode_joint_state, decode_pitch_trajectory

SCENARIO_KEY = 'hsv.scenario'      # custom_data: scenario YAML
RUN_KEY = 'hsv.run'                # custom_data: run info YAML (controller, law, source)
PARAMS_KEY = 'hsv.params'          # custom_data: every node's ROS parameters (params.yaml)
CHUNK_PERIOD_NS = T.NS_PER_S       # a chunk holds the samples of one second of simulated time
DEFAULT_COMPRESSION = 'zstd'

__all__ = ['RunBagWriter', 'RunData', 'load_run', 'run_topics', 'SCENARIO_KEY', 'RUN_KEY',
           'PARAMS_KEY',
           'CHUNK_PERIOD_NS', 'BagError']


def run_topics(topics: Sequence[T.Topic] = T.RECORDED, namespace: str = '/') -> list[BagTopic]:
    """The bag topics of a run: fully qualified names, the contract's types and QoS."""
    return [BagTopic(T.fully_qualified(t.name, namespace), t.type_name, [T.qos_rosbag2(t.qos)])
            for t in topics]


class EncodedRows:
    """The serialized messages of one topic for a whole run, encoded on demand: ``rows[a:b]``
    is ``encode(a, b)``, the (b − a, size) uint8 messages of samples a..b−1. :meth:`RunBagWriter.
    write_run` takes it beside plain arrays and encodes block by block (cache-friendly)."""

    def __init__(self, n: int, size: int, encode: Callable[[int, int], np.ndarray]) -> None:
        self.shape = (n, size)
        self._encode = encode

    def __getitem__(self, sl: slice) -> np.ndarray:
        a, b, _ = sl.indices(self.shape[0])
        return self._encode(a, b)

    def __len__(self) -> int:
        return self.shape[0]


class RunBagWriter:
    """Write a run bag; closed (readable) on exit of the ``with`` block and by :meth:`close`.

    Samples must come in increasing stamp order; :meth:`write_sample` takes one sample's
    messages, :meth:`write_run` a whole run's at once (numpy, the offline runner).
    """

    def __init__(self, path: Path | str, custom_data: Mapping[str, str],
                 topics: Sequence[T.Topic] = T.RECORDED, namespace: str = '/',
                 compression: str = DEFAULT_COMPRESSION) -> None:
        self.topics = tuple(topics)
        self._bag = BagWriter(path, run_topics(self.topics, namespace), custom_data,
                              compression)
        self.path = self._bag.path
        self._cids = {t.name: cid for t, cid in zip(self.topics, self._bag.channel_ids.values())}
        self._chunk = bytearray()
        self._index: dict[int, list[tuple[int, int]]] = {}
        self._period = -1
        self._start = self._end = 0
        self._last_ns = -1
        self.count = 0               # messages accepted
        self.last_ns = -1            # stamp of the newest sample accepted

    @property
    def channel_ids(self) -> dict[str, int]:
        """Contract topic name -> MCAP channel id."""
        return dict(self._cids)

    @property
    def bag_topics(self) -> list[str]:
        """The bag's topic names, fully qualified ('/hsv/measured', '/ns/hsv/measured'), in
        channel order: the form ``recorded_topics`` of the run record uses."""
        return [t.name for t in self._bag.topics]

    def write_sample(self, t_ns: int, items: Sequence[tuple[str, bytes]]) -> None:
        """The messages of one sample (contract topic name, serialized message), in order.
        After a write error (the bag is then closed with its complete chunks) every further
        sample raises that error again."""
        err = self._bag.error
        if err is not None:
            raise OSError(err.errno, err.strerror)
        if t_ns < self._last_ns:
            raise ValueError(f'sample stamped {t_ns} ns written after {self._last_ns} ns: a run '
                             'bag is written in log-time order')
        period = t_ns // CHUNK_PERIOD_NS
        if period != self._period:
            self._flush()
            self._period, self._start = period, t_ns
        chunk, index, cids, pack = self._chunk, self._index, self._cids, MESSAGE_HEADER.pack
        for topic, raw in items:
            cid = cids[topic]
            index.setdefault(cid, []).append((t_ns, len(chunk)))
            chunk += pack(OP_MESSAGE, MESSAGE_FIXED + len(raw), cid, 0, t_ns, t_ns)
            chunk += raw
        self._end = t_ns
        self._last_ns = self.last_ns = t_ns
        self.count += len(items)

    def _flush(self) -> None:
        if self._chunk:
            self._bag.write_chunk(bytes(self._chunk), self._index, self._start, self._end)
            self._chunk = bytearray()
            self._index = {}

    def write_run(self, t_ns: np.ndarray, messages: Sequence[tuple[str, np.ndarray]]) -> None:
        """Every sample of a run at once: ``messages`` are (topic, (n, size) uint8 serialized
        messages, one per sample), in the sample's topic order. Same bytes as
        :meth:`write_sample` sample by sample; the chunks are compressed on every core."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        n = len(t_ns)
        if n == 0:
            return
        if t_ns[0] < self._last_ns or np.any(np.diff(t_ns) < 0):
            raise ValueError('a run bag is written in log-time order')
        self._flush()
        width = sum(MESSAGE_HEADER.size + payload.shape[1] for _, payload in messages)
        periods = t_ns // CHUNK_PERIOD_NS
        cuts = np.flatnonzero(np.diff(periods)) + 1
        bounds = list(zip(np.r_[0, cuts].tolist(), np.r_[cuts, n].tolist()))
        self._bag.write_chunks(self._chunks(t_ns, messages, width, bounds))
        self.count += n * len(messages)
        self._last_ns = self.last_ns = int(t_ns[-1])
        self._period = int(periods[-1])

    def _chunks(self, t_ns: np.ndarray, messages: Sequence[tuple[str, np.ndarray]], width: int,
                bounds: list[tuple[int, int]], block: int = 64):
        """The chunks of :meth:`write_run`, their records built ``block`` chunks at a time
        (one sample's records per row of a (samples, width) array, filled column-wise: the
        block stays in the cache)."""
        head = MESSAGE_HEADER.size
        for g in range(0, len(bounds), block):
            group = bounds[g:g + block]
            a0, b0 = group[0][0], group[-1][1]
            rows = np.empty((b0 - a0, width), dtype=np.uint8)
            stamp = t_ns[a0:b0].astype('<u8').view(np.uint8).reshape(b0 - a0, 8)
            offsets, col = [], 0
            for topic, payload in messages:
                size = payload.shape[1]
                rows[:, col:col + head] = np.frombuffer(MESSAGE_HEADER.pack(
                    OP_MESSAGE, MESSAGE_FIXED + size, self._cids[topic], 0, 0, 0), np.uint8)
                rows[:, col + 15:col + 23] = stamp                          # log time
                rows[:, col + 23:col + 31] = stamp                          # publish time
                rows[:, col + head:col + head + size] = payload[a0:b0]
                offsets.append((self._cids[topic], col))
                col += head + size
            for a, b in group:
                local = np.arange(b - a, dtype=np.uint64) * np.uint64(width)
                stamps = t_ns[a:b].astype(np.uint64)
                index = {cid: np.stack([stamps, local + np.uint64(off)], axis=1)
                         for cid, off in offsets}
                yield rows[a - a0:b - a0].reshape(-1), index, int(t_ns[a]), int(t_ns[b - 1])

    def close(self, custom_data: Mapping[str, str] | None = None) -> None:
        """Write the last chunk, the summary and metadata.yaml (``custom_data`` updates keys).
        After a write error (disk full) the bag was already closed with its complete chunks."""
        if self._bag.closed:
            return
        try:
            self._flush()
        except OSError:
            return                   # write_chunk closed the bag with what was complete
        self._bag.close(custom_data)

    @property
    def error(self) -> OSError | None:
        return self._bag.error

    @property
    def written(self) -> int:
        """Messages in chunks on disk (accepted ones may still wait in the open chunk)."""
        return self._bag.message_count

    def __enter__(self) -> RunBagWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Reading


@dataclasses.dataclass(frozen=True)
class RunData:
    """A run as arrays on its sample grid (SI, rad). ``t_s`` is the sample time vector; a
    topic missing from the bag has no entries (see :meth:`missing`)."""

    path: Path | None
    custom_data: dict[str, str]
    t_s: np.ndarray
    reference: dict[str, np.ndarray]      # phi_r_rad, phi_r_dot_radps, phi_r_ddot_radps2
    measured: dict[str, np.ndarray]       # pitch_rad, pitch_rate_radps, fin_applied_rad, ...
    true_state: dict[str, np.ndarray]     # TRUE_STATE_FIELDS
    estimate: dict[str, np.ndarray]       # ESTIMATE_FIELDS
    fin_cmd_rad: np.ndarray
    internals: dict[str, np.ndarray]      # law-dependent
    counts: dict[str, int]                # messages per contract topic, and sample_time_ns
    topics: tuple[str, ...] = ()          # contract topics present in the bag

    def missing(self, *topics: T.Topic) -> list[str]:
        """The names of those ``topics`` the run has no messages of."""
        return [t.name for t in topics if not self.counts.get(t.name)]


REFERENCE_NAMES = ('phi_r_rad', 'phi_r_dot_radps', 'phi_r_ddot_radps2')
_MEASURED_NAMES = ('pitch_rad', 'fin_applied_rad', 'pitch_rate_radps', 'fin_rate_radps')
_CODECS = {T.MEASURED.name: T.MEASURED_CODEC, T.TRUE_STATE.name: T.TRUE_STATE_CODEC,
           T.ESTIMATE.name: T.ESTIMATE_CODEC, T.FIN_CMD.name: T.FIN_CMD_CODEC,
           T.REFERENCE.name: T.REFERENCE_CODEC}


def _names_of(topic: str, decoded_names: Sequence[str] | None) -> list[str]:
    if topic == T.REFERENCE.name:
        return list(REFERENCE_NAMES)
    if topic == T.MEASURED.name:
        return list(_MEASURED_NAMES)
    if topic == T.FIN_CMD.name:
        return ['fin_cmd_rad']
    return list(decoded_names or ())


def _payloads(blocks: list[np.ndarray]) -> np.ndarray | list[bytes]:
    """One (n, size) uint8 array when every message has the same size, else a list of bytes."""
    if all(b.dtype == np.uint8 for b in blocks) and len({b.shape[1] for b in blocks}) == 1:
        return np.concatenate(blocks)
    return [bytes(m) if not isinstance(m, bytes) else m for b in blocks for m in b]


def _decode_topic(topic: str, payloads: np.ndarray | list[bytes], path: Path
                  ) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(stamps, field names, values (n, k)) of one topic's messages ((n, size) uint8 when
    they all have one size)."""
    codec = _CODECS.get(topic)
    if isinstance(payloads, np.ndarray):
        raw, sizes = payloads, {payloads.shape[1]}
        payloads = [m.tobytes() for m in raw[:1]]          # the first, to find the fields
    else:
        raw, sizes = None, {len(p) for p in payloads}
    if codec is None and len(sizes) == 1 and topic != T.CLOCK.name:
        try:                          # a named vector of fixed fields (controller internals)
            _t, jn, pos, vel, eff = decode_joint_state(payloads[0])
            if len(jn) == len(pos) and not vel and not eff:
                codec = T.internals_codec(jn)
        except (ValueError, IndexError, UnicodeDecodeError):
            codec = None
    if raw is not None and codec is None:
        payloads = [m.tobytes() for m in raw]              # decoded one by one below
    if codec is not None and len(sizes) == 1:
        if raw is None:
            raw = np.frombuffer(b''.join(payloads), dtype=np.uint8).reshape(len(payloads), -1)
        out = codec.decode_many(raw)
        if out is not None:
            names = codec.names if topic not in (T.REFERENCE.name,) else None
            return out[0], _names_of(topic, names), out[1]
    # Any other shape (e.g. a user's controller with other joint names): one by one.
    if raw is not None and len(payloads) != len(raw):
        payloads = [m.tobytes() for m in raw]
    stamps, rows, names = [], [], None
    try:
        for p in payloads:
            if topic == T.REFERENCE.name:
                t_ns, vals = decode_pitch_trajectory(p)
                msg_names = REFERENCE_NAMES
            else:
                t_ns, jn, pos, vel, _eff = decode_joint_state(p)
                if topic == T.MEASURED.name:
                    idx = {n: i for i, n in enumerate(jn)}
                    p_i, f_i = idx[T.PITCH_JOINT], idx[T.FIN_JOINT]
                    vals = (pos[p_i], pos[f_i], vel[p_i], vel[f_i])
                    msg_names = _MEASURED_NAMES
                elif topic == T.FIN_CMD.name:
                    vals = (pos[list(jn).index(T.FIN_JOINT)] if T.FIN_JOINT in jn else pos[0],)
                    msg_names = ('fin_cmd_rad',)
                else:
                    vals, msg_names = pos, tuple(jn)
                if len(msg_names) != len(vals):
                    raise ValueError(f'{len(msg_names)} names but {len(vals)} values')
            if names is None:
                names = list(msg_names)
            elif list(msg_names) != names:
                raise ValueError(f'field names change from {names} to {list(msg_names)}')
            stamps.append(t_ns)
            rows.append(vals)
    except (ValueError, KeyError, IndexError, UnicodeDecodeError) as exc:
        raise BagError(f'bag {path} holds a malformed {topic} message: {exc}') from None
    return (np.array(stamps, dtype=np.int64), names or [],
            np.array(rows, dtype=float).reshape(len(rows), -1))


def load_run(path: Path | str | Bag) -> RunData:
    """Read a run bag (a path, or a :class:`~hsv_bag.rosbag2.Bag` already opened and checked)
    onto its sample grid (the stamps of ``hsv/measured``); NaN where a sample's message is
    missing. Needs ``hsv/measured``; every other topic is optional."""
    bag = path if isinstance(path, Bag) else open_bag(path)
    contract = {}
    for name, _type in bag.topics.values():
        t = T.contract_topic(name)
        if t is not None:
            contract[name] = t.name
    by_topic = {contract[name]: _payloads(blocks)
                for name, (_logs, blocks) in bag.topic_arrays(list(contract)).items()}
    meas = by_topic.get(T.MEASURED.name)
    if meas is None or not len(meas):
        raise BagError(f'{bag.path} is not a run bag: it holds no {T.MEASURED.name} messages')
    decoded = {topic: _decode_topic(topic, payloads, bag.path)
               for topic, payloads in by_topic.items() if topic not in (T.CLOCK.name,
                                                                         T.READY.name)}
    stamps = np.unique(decoded[T.MEASURED.name][0])
    if len(stamps) < 2:
        raise BagError(f'{bag.path} holds fewer than two samples: not a usable run bag')
    n = len(stamps)
    grids: dict[str, dict[str, np.ndarray]] = {}
    for topic, (t_ns, names, values) in decoded.items():
        k = np.searchsorted(stamps, t_ns)
        ok = (k < n) & (stamps[np.minimum(k, n - 1)] == t_ns)
        grid = {}
        for j, name in enumerate(names):
            arr = np.full(n, np.nan)
            arr[k[ok]] = values[ok, j]
            grid[name] = arr
        grids[topic] = grid
    empty: dict[str, np.ndarray] = {}
    counts = {t.name: len(by_topic.get(t.name, ())) for t in T.RECORDED}
    counts['sample_time_ns'] = int(stamps[1] - stamps[0])
    return RunData(
        path=bag.path, custom_data=bag.custom_data, t_s=T.seconds(stamps),
        reference=grids.get(T.REFERENCE.name, empty), measured=grids[T.MEASURED.name],
        true_state=grids.get(T.TRUE_STATE.name, empty),
        estimate=grids.get(T.ESTIMATE.name, empty),
        fin_cmd_rad=grids.get(T.FIN_CMD.name, {}).get('fin_cmd_rad', np.full(n, np.nan)),
        internals=grids.get(T.INTERNALS.name, empty), counts=counts,
        topics=tuple(t for t in by_topic))
