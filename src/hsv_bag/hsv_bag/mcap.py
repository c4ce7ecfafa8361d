"""MCAP files as rosbag2 writes them: a chunked writer with CRCs, a checking reader, recovery.

The format is the MCAP specification (https://mcap.dev/spec, version 0): the magic
``\\x89MCAP0\\r\\n``, then records of ``opcode (u8), length (u64), body``; little-endian
integers, strings and byte arrays with a u32 length prefix (u64 for a chunk's records), maps
with a u32 byte-length prefix. This module writes what ``rosbag2_storage_mcap`` writes for the
``ros2`` profile: Header, Schemas (``ros2msg``), Channels (``cdr``, with
``offered_qos_profiles`` and ``topic_type_hash`` metadata), Metadata records, Chunks of messages
with their MessageIndex records, then DataEnd and a summary (schemas, channels, chunk indexes,
metadata indexes, statistics, summary offsets) and the Footer.

What it adds over a minimal writer, and why:

* every Chunk carries the CRC32 of its uncompressed records, DataEnd the CRC of the data
  section and the Footer the CRC of the summary, and :class:`McapReader` checks them: one
  flipped bit anywhere is an error, never silently wrong data;
* the caller decides where a chunk ends (:meth:`McapWriter.add_chunk`), so the run bags close a
  chunk every second of simulated time: a killed recorder loses at most that;
* :func:`scan` reads a file without its summary (a recorder killed by SIGKILL, a power cut, a
  bag truncated or with corrupt bytes in the middle) chunk by chunk, skipping chunks whose CRC
  fails and resynchronising on the next intact chunk; :func:`rewrite` builds a closed file from
  what it found, and :meth:`McapWriter.finish_after_error` closes a file in place after a
  failed write (disk full) by truncating it to its last complete chunk.

Compression of chunks: ``zstd`` (rosbag2's default MCAP profile) or none.
"""
from __future__ import annotations

import dataclasses
import os
import struct
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np

from hsv_msgs_py.kernels import njit

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL = 0x01, 0x02, 0x03, 0x04
OP_MESSAGE, OP_CHUNK = 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F
_KNOWN_OPS = frozenset(range(0x01, 0x10))
_REC = struct.Struct('<BQ')                    # opcode, length
MESSAGE_HEADER = struct.Struct('<BQHIQQ')      # a whole Message record before its data
MESSAGE_FIXED = 22                             # Message body bytes before the data
_CHUNK_HEAD = struct.Struct('<QQQI')           # start, end, uncompressed size, uncompressed CRC
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
LIBRARY = 'hsv_bag (MCAP spec v0)'
COMPRESSIONS = ('zstd', '')
ZSTD_LEVEL = 1        # fastest default level; see docs/bags.md for the measured ratio and cost


class McapError(ValueError):
    """An MCAP file is not readable as written: the message is one line."""


class NotClosedError(McapError):
    """The file has no summary and footer: the writer did not close it."""


def _zstd():
    try:
        from backports import zstd
    except ImportError:  # Python >= 3.14
        from compression import zstd  # type: ignore[no-redef]
    return zstd


def _string(text: str) -> bytes:
    data = text.encode()
    return _U32.pack(len(data)) + data


def _map(items: Mapping[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in items.items())
    return _U32.pack(len(body)) + body


def record(op: int, body: bytes) -> bytes:
    return _REC.pack(op, len(body)) + body


def seconds_text(t_ns: int) -> str:
    """A log time [ns] as exact seconds for a person, trailing zeros dropped: 12990000000 ->
    '12.99', 12000000000 -> '12'."""
    sec, ns = divmod(int(t_ns), 1_000_000_000)
    return f'{sec}.{ns:09d}'.rstrip('0').rstrip('.')


@dataclasses.dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclasses.dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclasses.dataclass(frozen=True)
class ChunkIndex:
    message_start_time: int
    message_end_time: int
    chunk_start_offset: int
    chunk_length: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int

    def body(self) -> bytes:
        offsets = b''.join(_U16.pack(c) + _U64.pack(o)
                           for c, o in self.message_index_offsets.items())
        return (struct.pack('<QQQQ', self.message_start_time, self.message_end_time,
                            self.chunk_start_offset, self.chunk_length)
                + _U32.pack(len(offsets)) + offsets + _U64.pack(self.message_index_length)
                + _string(self.compression)
                + struct.pack('<QQ', self.compressed_size, self.uncompressed_size))


def schema_record(s: Schema) -> bytes:
    return record(OP_SCHEMA, _U16.pack(s.id) + _string(s.name) + _string(s.encoding)
                  + _U32.pack(len(s.data)) + s.data)


def channel_record(c: Channel) -> bytes:
    return record(OP_CHANNEL, _U16.pack(c.id) + _U16.pack(c.schema_id) + _string(c.topic)
                  + _string(c.message_encoding) + _map(c.metadata))


def metadata_record(name: str, items: Mapping[str, str]) -> bytes:
    return record(OP_METADATA, _string(name) + _map(items))


@dataclasses.dataclass
class _Stats:
    message_count: int = 0
    start: int = 0
    end: int = 0
    per_channel: dict[int, int] = dataclasses.field(default_factory=dict)


class McapWriter:
    """Write one MCAP file: schemas and channels first, then whole chunks, then :meth:`close`.

    The file is created with its header, schemas, channels and the given Metadata records and
    flushed to disk before the constructor returns, so it is readable by :func:`scan` from then
    on, whatever happens to the writing process. ``compression`` is 'zstd' or ''.
    """

    def __init__(self, path: Path | str, schemas: Sequence[Schema], channels: Sequence[Channel],
                 metadata: Sequence[tuple[str, Mapping[str, str]]] = (),
                 compression: str = 'zstd', profile: str = 'ros2') -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression {compression!r} is not allowed: allowed '
                             + ', '.join(repr(c) for c in COMPRESSIONS))
        self.path = Path(path)
        self.compression = compression
        self._compress = (lambda b: _zstd().compress(b, ZSTD_LEVEL)) if compression else None
        self.schemas = list(schemas)
        self.channels = list(channels)
        # Unbuffered: every write reaches the kernel at once, so after a failed write (a full
        # disk) nothing is left in a buffer to land later, and the file can be cut back.
        self._file: BinaryIO = open(self.path, 'xb', buffering=0)  # noqa: SIM115 (kept)
        self._crc = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[tuple[int, int, str]] = []
        self._stats = _Stats(per_channel={c.id: 0 for c in self.channels})
        self.closed = False
        head = bytearray(MAGIC + record(OP_HEADER, _string(profile) + _string(LIBRARY)))
        head += b''.join(schema_record(s) for s in self.schemas)
        head += b''.join(channel_record(c) for c in self.channels)
        for name, items in metadata:
            rec = metadata_record(name, items)
            self._metadata_indexes.append((len(head), len(rec), name))
            head += rec
        self._write(bytes(head))
        self.flush()
        self.good_size = self._offset = len(head)   # bytes that form a complete file prefix

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = self._file.write(view)
            view = view[n:]
        self._crc = zlib.crc32(data, self._crc)

    def flush(self) -> None:
        os.fsync(self._file.fileno())

    @property
    def chunk_count(self) -> int:
        return len(self._chunk_indexes)

    @property
    def message_count(self) -> int:
        return self._stats.message_count

    @property
    def start_time_ns(self) -> int:
        return self._stats.start

    @property
    def end_time_ns(self) -> int:
        return self._stats.end

    def channel_count(self, channel_id: int) -> int:
        return self._stats.per_channel[channel_id]

    def summary_size_estimate(self) -> int:
        """Bytes :meth:`close` will write from now (the caller's disk reserve)."""
        per_chunk = 70 + 10 * len(self.channels)
        return (4096 + sum(len(schema_record(s)) for s in self.schemas)
                + sum(len(channel_record(c)) for c in self.channels)
                + per_chunk * (len(self._chunk_indexes) + 1))

    def add_chunk(self, records: bytes, index: Mapping[int, Sequence[tuple[int, int]]],
                  start_ns: int, end_ns: int) -> None:
        """Write one chunk of Message records (their bytes, in the order they were written)
        and its message indexes: ``index`` maps channel id to (log time, offset of the record
        within ``records``) pairs."""
        crc, data = self._prepare(records)
        self._append(len(records), crc, data, index, start_ns, end_ns)

    def _prepare(self, records: bytes) -> tuple[int, bytes]:
        """(CRC, compressed bytes) of a chunk's records (thread-safe: zlib and zstd release
        the GIL, so chunks can be prepared in parallel)."""
        return zlib.crc32(records), self._compress(records) if self._compress else records

    def add_chunks(self, chunks: Iterable[tuple[bytes, Mapping[int, Sequence[tuple[int, int]]],
                                                int, int]], batch: int = 64) -> None:
        """:meth:`add_chunk` for each of ``chunks`` in order (the bytes on disk are the same as
        one by one). A pool compresses one batch while the caller's iterator produces the
        next (zlib and zstd release the GIL): on two cores compression costs little wall
        time."""
        from concurrent.futures import ThreadPoolExecutor
        from itertools import islice
        it, prev = iter(chunks), []
        with ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1))) as pool:
            while True:
                part = list(islice(it, batch))
                futures = [pool.submit(self._prepare, c[0]) for c in part]
                for (records, index, start, end), fut in prev:
                    crc, data = fut.result()
                    self._append(len(records), crc, data, index, start, end)
                if not part:
                    return
                prev = list(zip(part, futures))

    def _append(self, size: int, crc: int, data: bytes,
                index: Mapping[int, Sequence[tuple[int, int]]], start_ns: int,
                end_ns: int) -> None:
        body = (_CHUNK_HEAD.pack(start_ns, end_ns, size, crc)
                + _string(self.compression) + _U64.pack(len(data)))
        chunk = _REC.pack(OP_CHUNK, len(body) + len(data)) + body
        chunk_start = self._offset
        parts = [chunk, data]
        offsets: dict[int, int] = {}
        pos = chunk_start + len(chunk) + len(data)
        per_channel: dict[int, int] = {}
        for cid in sorted(index):
            entries = index[cid]
            if len(entries) == 0:
                continue
            if hasattr(entries, 'tobytes'):                    # (n, 2) uint64 array
                packed = entries.astype('<u8', copy=False).tobytes()
            else:
                packed = struct.pack(f'<{2 * len(entries)}Q', *(v for e in entries for v in e))
            rec = _REC.pack(OP_MESSAGE_INDEX, 6 + len(packed)) + _U16.pack(cid) \
                + _U32.pack(len(packed)) + packed
            offsets[cid] = pos
            pos += len(rec)
            parts.append(rec)
            per_channel[cid] = len(entries)
        blob = b''.join(parts)
        self._write(blob)                 # only what was written counts from here on
        self._offset += len(blob)
        for cid, count in per_channel.items():
            self._stats.per_channel[cid] += count
        n = sum(per_channel.values())
        self._chunk_indexes.append(ChunkIndex(
            start_ns, end_ns, chunk_start, len(chunk) + len(data), offsets,
            self._offset - chunk_start - len(chunk) - len(data), self.compression, len(data),
            size))
        st = self._stats
        if st.message_count == 0 or start_ns < st.start:
            st.start = start_ns
        if st.message_count == 0 or end_ns > st.end:
            st.end = end_ns
        st.message_count += n
        self.good_size = self._offset

    def close(self) -> None:
        """DataEnd, the summary and the footer; the file is then complete."""
        if self.closed:
            return
        self._finish()

    def finish_after_error(self) -> None:
        """Close a file whose last write failed (e.g. ENOSPC): truncate it to the last complete
        chunk and write the summary for what is there."""
        if self.closed:
            return
        self._file.truncate(self.good_size)
        self._file.seek(self.good_size)
        with open(self.path, 'rb') as f:
            self._crc = zlib.crc32(f.read(self.good_size))
        self._offset = self.good_size
        self._finish()

    def _finish(self) -> None:
        f = self._file
        self._write(record(OP_DATA_END, _U32.pack(self._crc)))
        summary_start = self._offset + 13
        parts: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b''.join(schema_record(s) for s in self.schemas)),
            (OP_CHANNEL, b''.join(channel_record(c) for c in self.channels)),
            (OP_CHUNK_INDEX, b''.join(record(OP_CHUNK_INDEX, ci.body())
                                      for ci in self._chunk_indexes)),
            (OP_METADATA_INDEX, b''.join(record(OP_METADATA_INDEX, struct.pack('<QQ', o, n)
                                                + _string(name))
                                         for o, n, name in self._metadata_indexes)),
        ]
        st = self._stats
        counts = b''.join(_U16.pack(c) + _U64.pack(n) for c, n in sorted(st.per_channel.items()))
        stats_body = (struct.pack('<QHIIIIQQ', st.message_count, len(self.schemas),
                                  len(self.channels), 0, len(self._metadata_indexes),
                                  len(self._chunk_indexes), st.start, st.end)
                      + _U32.pack(len(counts)) + counts)
        parts.append((OP_STATISTICS, record(OP_STATISTICS, stats_body)))
        summary = bytearray()
        offsets = bytearray()
        for op, blob in parts:
            if blob:
                offsets += record(OP_SUMMARY_OFFSET, struct.pack('<BQQ', op,
                                                                 summary_start + len(summary),
                                                                 len(blob)))
                summary += blob
        summary_offset_start = summary_start + len(summary)
        tail = bytes(summary + offsets)
        footer_fields = struct.pack('<QQ', summary_start, summary_offset_start)
        crc = zlib.crc32(tail + _REC.pack(OP_FOOTER, 20) + footer_fields)
        self._write(tail + record(OP_FOOTER, footer_fields + _U32.pack(crc)) + MAGIC)
        os.fsync(f.fileno())
        f.close()
        self.closed = True

    def abandon(self) -> None:
        """Close the file handle without writing anything more (the file stays scannable)."""
        try:
            self._file.close()
        except OSError:
            pass
        self.closed = True


# ---------------------------------------------------------------------------------------------
# Reading


@dataclasses.dataclass
class McapContents:
    """What a file holds: schemas, channels, metadata records, chunk indexes, statistics."""

    profile: str
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    metadata: dict[str, dict[str, str]]
    chunks: list[ChunkIndex]
    message_count: int
    start_ns: int
    end_ns: int
    channel_counts: dict[int, int]


class _Buf:
    __slots__ = ('data', 'pos', 'where')

    def __init__(self, data: bytes, where: str) -> None:
        self.data, self.pos, self.where = data, 0, where

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > len(self.data):
            raise McapError(f'{self.where}: a field runs past the end of its record')
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack(self.take(8))[0]

    def string(self) -> str:
        try:
            return self.take(self.u32()).decode()
        except UnicodeDecodeError:
            raise McapError(f'{self.where}: a string is not UTF-8') from None

    def smap(self) -> dict[str, str]:
        end = self.pos + self.u32()
        out = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        return out


def _parse_schema(b: _Buf) -> Schema:
    sid = b.u16()
    name, enc = b.string(), b.string()
    return Schema(sid, name, enc, b.take(b.u32()))


def _parse_channel(b: _Buf) -> Channel:
    cid, sid = b.u16(), b.u16()
    topic, enc = b.string(), b.string()
    return Channel(cid, sid, topic, enc, b.smap())


def _parse_chunk_index(b: _Buf) -> ChunkIndex:
    start, end, off, length = struct.unpack('<QQQQ', b.take(32))
    n = b.u32()
    offsets = {}
    for _ in range(n // 10):
        cid = b.u16()
        offsets[cid] = b.u64()
    mi_len = b.u64()
    comp = b.string()
    csize, usize = struct.unpack('<QQ', b.take(16))
    return ChunkIndex(start, end, off, length, offsets, mi_len, comp, csize, usize)


def _records(data: bytes, where: str) -> Iterator[tuple[int, int, bytes]]:
    """(offset, opcode, body) of the records of ``data`` (a chunk's or a section's bytes)."""
    pos, n = 0, len(data)
    while pos < n:
        if pos + 9 > n:
            raise McapError(f'{where}: a record header at byte {pos} is cut off')
        op, length = _REC.unpack_from(data, pos)
        if op not in _KNOWN_OPS or pos + 9 + length > n:
            raise McapError(f'{where}: malformed record at byte {pos} (opcode {op:#x}, length '
                            f'{length})')
        yield pos, op, data[pos + 9:pos + 9 + length]
        pos += 9 + length


def decompress(compression: str, data: bytes, size: int, where: str) -> bytes:
    if compression == 'zstd':
        try:
            out = _zstd().decompress(data)
        except Exception as exc:          # zstd raises its own error type
            raise McapError(f'{where}: zstd data is corrupt ({exc})') from None
    elif compression == '':
        out = data
    else:
        raise McapError(f'{where}: unsupported chunk compression {compression!r}')
    if len(out) != size:
        raise McapError(f'{where}: {len(out)} bytes after decompression, the chunk says {size}')
    return out


def parse_chunk(body: bytes, where: str, check_crc: bool = True) -> tuple[int, int, bytes]:
    """(start, end, uncompressed records) of a Chunk body, its CRC checked."""
    b = _Buf(body, where)
    start, end, usize, crc = _CHUNK_HEAD.unpack(b.take(_CHUNK_HEAD.size))
    comp = b.string()
    data = b.take(b.u64())
    records = decompress(comp, data, usize, where)
    if check_crc and crc != 0 and zlib.crc32(records) != crc:
        raise McapError(f'{where}: CRC mismatch (the chunk\'s bytes were changed after it was '
                        'written)')
    return start, end, records


def iter_chunk_messages(records: bytes, where: str
                        ) -> Iterator[tuple[int, int, int, bytes]]:
    """(channel id, log time, publish time, data) of the Message records of a chunk."""
    for _pos, op, body in _records(records, where):
        if op == OP_MESSAGE:
            if len(body) < MESSAGE_FIXED:
                raise McapError(f'{where}: a message record is too short')
            cid, _seq, log, pub = struct.unpack_from('<HIQQ', body)
            yield cid, log, pub, body[MESSAGE_FIXED:]


@njit
def scan_messages(buf, known_ops):
    """The Message records of one chunk's uncompressed records ``buf`` (uint8): (channel ids,
    log times, payload starts, payload sizes, bad) where ``bad`` is the byte of the first
    malformed record (-1: none). Record layout: opcode u8, length u64, body."""
    n = buf.shape[0]
    cap = n // (9 + MESSAGE_FIXED) + 1
    cids = np.empty(cap, np.int64)
    logs = np.empty(cap, np.int64)
    starts = np.empty(cap, np.int64)
    sizes = np.empty(cap, np.int64)
    m, pos = 0, 0
    while pos < n:
        if pos + 9 > n:
            return cids[:m], logs[:m], starts[:m], sizes[:m], pos
        op = buf[pos]
        length = 0
        for b in range(8):
            length |= np.int64(buf[pos + 1 + b]) << (8 * b)
        if not known_ops[op] or length < 0 or pos + 9 + length > n:
            return cids[:m], logs[:m], starts[:m], sizes[:m], pos
        if op == OP_MESSAGE:
            if length < MESSAGE_FIXED:
                return cids[:m], logs[:m], starts[:m], sizes[:m], pos
            body = pos + 9
            cids[m] = np.int64(buf[body]) | (np.int64(buf[body + 1]) << 8)
            t = 0
            for b in range(8):
                t |= np.int64(buf[body + 6 + b]) << (8 * b)
            logs[m], starts[m], sizes[m] = t, body + MESSAGE_FIXED, length - MESSAGE_FIXED
            m += 1
        pos += 9 + length
    return cids[:m], logs[:m], starts[:m], sizes[:m], -1


KNOWN_OPCODES = np.zeros(256, dtype=np.bool_)   # _KNOWN_OPS as a table for the kernel
KNOWN_OPCODES[list(_KNOWN_OPS)] = True


def _chunk_messages(records: bytes, channel_ids: set[int] | None, where: str
                    ) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """{channel: (log times, payloads)} of one chunk's records (see message_arrays)."""
    buf = np.frombuffer(records, dtype=np.uint8)
    cids, logs, starts, sizes, bad = scan_messages(buf, KNOWN_OPCODES)
    if bad >= 0:
        raise McapError(f'{where}: malformed record at byte {bad}')
    out = {}
    for cid in np.unique(cids):
        if channel_ids is not None and int(cid) not in channel_ids:
            continue
        sel = cids == cid
        st, sz = starts[sel], sizes[sel]
        if sz.size and np.all(sz == sz[0]):
            blocks = buf[st[:, None] + np.arange(sz[0], dtype=np.int64)]
        else:
            blocks = np.empty(len(st), dtype=object)
            blocks[:] = [records[a:a + b] for a, b in zip(st.tolist(), sz.tolist())]
        out[int(cid)] = (logs[sel], blocks)
    return out


class McapReader:
    """A closed MCAP file: summary, chunks with their CRCs checked, messages in file order."""

    def __init__(self, path: Path | str, hint: str = '') -> None:
        self.path = Path(path)
        self.hint = hint                       # appended to errors (what to do about them)
        self.size = self.path.stat().st_size
        with open(self.path, 'rb') as f:
            head = f.read(8)
            if head != MAGIC:
                raise McapError(self._msg('is not an MCAP file (no MCAP magic at its start)'))
            if self.size < 8 + 9 + 20 + 8:
                raise NotClosedError(self._msg('has no footer: it was not closed'))
            f.seek(self.size - 8 - 29)
            tail = f.read(37)
            if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
                raise NotClosedError(self._msg('has no summary or footer: it was not closed '
                                               '(the recorder was killed or the file is '
                                               'truncated)'))
            summary_start, offset_start, crc = struct.unpack_from('<QQI', tail, 9)
            if not 0 < summary_start <= self.size - 37:
                raise McapError(self._msg('has a corrupt footer'))
            f.seek(summary_start)
            summary = f.read(self.size - 37 - summary_start)
        if crc != 0 and zlib.crc32(summary + tail[:25]) != crc:
            raise McapError(self._msg('summary CRC mismatch (the file\'s index was changed after '
                                      'it was written)'))
        self.contents = self._summary(summary)
        self.chunks_in_file_order = sorted(self.contents.chunks,
                                           key=lambda c: c.chunk_start_offset)
        self._chunk_number = {c.chunk_start_offset: i + 1
                              for i, c in enumerate(self.chunks_in_file_order)}

    def _msg(self, text: str) -> str:
        return self._hinted(f'{self.path} {text}')

    def _hinted(self, text: str) -> str:
        return text + (f'; {self.hint}' if self.hint else '')

    def chunk_where(self, ci: ChunkIndex) -> str:
        """The file and the chunk, as every error about a chunk names them: its number in file
        order, the log-time range of its messages and its offset."""
        return (f'{self.path}: chunk {self._chunk_number[ci.chunk_start_offset]} of '
                f'{len(self.chunks_in_file_order)} (log time '
                f'{seconds_text(ci.message_start_time)}-{seconds_text(ci.message_end_time)} s, '
                f'at byte {ci.chunk_start_offset})')

    def _summary(self, summary: bytes) -> McapContents:
        schemas, channels, chunks, meta_index = {}, {}, [], []
        stats = (0, 0, 0, {})
        where = f'{self.path} summary'
        try:
            for _pos, op, body in _records(summary, where):
                b = _Buf(body, where)
                if op == OP_SCHEMA:
                    s = _parse_schema(b)
                    schemas[s.id] = s
                elif op == OP_CHANNEL:
                    c = _parse_channel(b)
                    channels[c.id] = c
                elif op == OP_CHUNK_INDEX:
                    chunks.append(_parse_chunk_index(b))
                elif op == OP_METADATA_INDEX:
                    off, length = struct.unpack('<QQ', b.take(16))
                    meta_index.append((off, length, b.string()))
                elif op == OP_STATISTICS:
                    mc, _ns, _nc, _na, _nm, _nch, start, end = struct.unpack(
                        '<QHIIIIQQ', b.take(42))
                    counts = {}
                    for _ in range(b.u32() // 10):
                        cid = b.u16()
                        counts[cid] = b.u64()
                    stats = (mc, start, end, counts)
            profile, metadata = '', {}
            with open(self.path, 'rb') as f:
                f.seek(8)
                head = f.read(9)
                if len(head) == 9 and head[0] == OP_HEADER:
                    profile = _Buf(f.read(_REC.unpack(head)[1]), where).string()
                for off, length, name in meta_index:
                    f.seek(off)
                    raw = f.read(length)
                    if len(raw) != length or raw[0] != OP_METADATA:
                        raise McapError(f'metadata record {name!r} at byte {off} is missing')
                    b = _Buf(raw[9:], where)
                    b.string()
                    metadata[name] = b.smap()
        except (McapError, struct.error) as exc:
            raise McapError(self._msg(f'has a corrupt summary: {exc}')) from None
        return McapContents(profile, schemas, channels, metadata, chunks, stats[0], stats[1],
                            stats[2], stats[3])

    def chunk_records(self, ci: ChunkIndex, f: BinaryIO) -> bytes:
        """The uncompressed records of one chunk, CRC checked."""
        f.seek(ci.chunk_start_offset)
        return self._checked_chunk(ci, f.read(ci.chunk_length))

    def _checked_chunk(self, ci: ChunkIndex, raw: bytes) -> bytes:
        """The uncompressed records of chunk ``ci`` from its record's bytes ``raw``, CRC
        checked; the error names the file and the chunk (:meth:`chunk_where`)."""
        where = self.chunk_where(ci)
        if len(raw) != ci.chunk_length or raw[:1] != bytes((OP_CHUNK,)):
            raise McapError(self._hinted(f'{where} is missing or overwritten'))
        try:
            return parse_chunk(raw[9:], where)[2]
        except McapError as exc:
            raise McapError(self._hinted(str(exc))) from None

    def iter_messages(self, channel_ids: set[int] | None = None
                      ) -> Iterator[tuple[int, int, int, bytes]]:
        """(channel id, log time, publish time, data) of every message, chunk by chunk."""
        with open(self.path, 'rb') as f:
            for ci in self.chunks_in_file_order:
                records = self.chunk_records(ci, f)
                try:
                    for cid, log, pub, data in iter_chunk_messages(records,
                                                                   self.chunk_where(ci)):
                        if channel_ids is None or cid in channel_ids:
                            yield cid, log, pub, data
                except McapError as exc:
                    raise McapError(self._hinted(str(exc))) from None

    def message_arrays(self, channel_ids: set[int] | None = None
                       ) -> dict[int, tuple[np.ndarray, list[np.ndarray]]]:
        """Every message per channel without a Python object per message: {channel id: (log
        times (int64), [per chunk: (m, size) uint8 payloads of equal size, or an object array
        of bytes when a chunk's sizes differ])}, in file order, chunks CRC checked."""
        out: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}
        with open(self.path, 'rb') as f:
            for ci in self.chunks_in_file_order:
                records = self.chunk_records(ci, f)
                try:
                    found = _chunk_messages(records, channel_ids, self.chunk_where(ci))
                except McapError as exc:
                    raise McapError(self._hinted(str(exc))) from None
                for cid, (logs, blocks) in found.items():
                    dest = out.setdefault(cid, ([], []))
                    dest[0].append(logs)
                    dest[1].append(blocks)
        return {cid: (np.concatenate(logs), blocks) for cid, (logs, blocks) in out.items()}

    def verify_data(self) -> bytes:
        """Check the data section's CRC (DataEnd): every byte before the summary, message
        indexes included (about 5 GB/s); returns the file's bytes. On a mismatch the chunks are
        checked one by one, so that the error names the changed chunk (:meth:`chunk_where`)."""
        with open(self.path, 'rb') as f:
            data = f.read()
        summary_start = struct.unpack_from('<Q', data, self.size - 8 - 20)[0]
        end = summary_start - 13
        if end < 8 or data[end] != OP_DATA_END:
            raise McapError(self._msg('has no DataEnd record before its summary'))
        (crc,) = _U32.unpack_from(data, end + 9)
        if crc != 0 and zlib.crc32(data[:end]) != crc:
            self._check_chunks(data)
            raise McapError(self._msg('data section CRC mismatch (bytes were changed after they '
                                      'were written) outside its chunks: every chunk with a CRC '
                                      'checks out, a message index, schema, channel or metadata '
                                      'record was changed'))
        return data

    def _check_chunks(self, data: bytes) -> None:
        """Every chunk of the file's bytes ``data`` checked, in file order."""
        for ci in self.chunks_in_file_order:
            self._checked_chunk(ci, data[ci.chunk_start_offset:
                                         ci.chunk_start_offset + ci.chunk_length])

    def verify(self) -> None:
        """Check the data section's CRC and every chunk's CRC."""
        self._check_chunks(self.verify_data())


# ---------------------------------------------------------------------------------------------
# Recovery


@dataclasses.dataclass
class ScanResult:
    """What :func:`scan` found in a file read from its start without its summary."""

    profile: str
    schemas: list[Schema]
    channels: list[Channel]
    metadata: list[tuple[str, dict[str, str]]]
    chunks: list[tuple[bytes, int, int]]          # (uncompressed records, start, end)
    dropped: list[str]                            # why each skipped region was skipped
    closed: bool                                  # the file ends with its summary


def scan(path: Path | str) -> ScanResult:
    """Read every intact record of ``path`` from its start: chunks whose CRC checks out are
    kept; a corrupt region is skipped by searching for the next intact chunk."""
    data = Path(path).read_bytes()
    if data[:8] != MAGIC:
        raise McapError(f'{path} is not an MCAP file (no MCAP magic at its start)')
    res = ScanResult('', [], [], [], [], [], False)
    pos, n = 8, len(data)
    while pos < n:
        if pos + 9 > n:
            res.dropped.append(f'{n - pos} bytes at the end (a record cut off)')
            break
        op, length = _REC.unpack_from(data, pos)
        end = pos + 9 + length
        if op not in _KNOWN_OPS or end > n:
            nxt = _next_chunk(data, pos + 1)
            what = 'cut off' if op in _KNOWN_OPS else 'corrupt'
            res.dropped.append(f'bytes {pos}..{(nxt or n) - 1} ({what})')
            if nxt is None:
                break
            pos = nxt
            continue
        body = data[pos + 9:end]
        try:
            b = _Buf(body, f'{path} at byte {pos}')
            if op == OP_HEADER:
                res.profile = b.string()
            elif op == OP_SCHEMA:
                res.schemas.append(_parse_schema(b))
            elif op == OP_CHANNEL:
                res.channels.append(_parse_channel(b))
            elif op == OP_METADATA:
                name = b.string()
                res.metadata.append((name, b.smap()))
            elif op == OP_CHUNK:
                start, stop, records = parse_chunk(body, f'chunk at byte {pos}')
                list(iter_chunk_messages(records, f'chunk at byte {pos}'))   # records parse
                res.chunks.append((records, start, stop))
            elif op == OP_DATA_END:
                res.closed = True
                break                     # the summary follows: everything is in the data
        except McapError as exc:
            res.dropped.append(f'record at byte {pos}: {exc}')
            nxt = _next_chunk(data, pos + 1)
            if nxt is None:
                break
            pos = nxt
            continue
        pos = end
    return res


def _next_chunk(data: bytes, start: int) -> int | None:
    """Offset of the next Chunk record at or after ``start`` whose CRC checks out."""
    pos = data.find(bytes([OP_CHUNK]), start)
    while pos != -1:
        if pos + 9 <= len(data):
            _op, length = _REC.unpack_from(data, pos)
            end = pos + 9 + length
            if end <= len(data) and length >= _CHUNK_HEAD.size + 12:
                try:
                    parse_chunk(data[pos + 9:end], 'probe')
                    return pos
                except (McapError, struct.error):
                    pass
        pos = data.find(bytes([OP_CHUNK]), pos + 1)
    return None


def chunk_index(records: bytes) -> dict[int, list[tuple[int, int]]]:
    """The message index of a chunk's records: channel -> [(log time, offset)]."""
    out: dict[int, list[tuple[int, int]]] = {}
    for pos, op, body in _records(records, 'chunk'):
        if op == OP_MESSAGE:
            cid, _seq, log = struct.unpack_from('<HIQ', body)
            out.setdefault(cid, []).append((log, pos))
    return out


def rewrite(found: ScanResult, out_path: Path | str, compression: str = 'zstd') -> McapWriter:
    """A closed file at ``out_path`` with everything :func:`scan` found."""
    seen_s: dict[int, Schema] = {s.id: s for s in found.schemas}
    seen_c: dict[int, Channel] = {c.id: c for c in found.channels}
    w = McapWriter(out_path, list(seen_s.values()), list(seen_c.values()), found.metadata,
                   compression, found.profile or 'ros2')
    for records, start, end in found.chunks:
        w.add_chunk(records, chunk_index(records), start, end)
    w.close()
    return w
