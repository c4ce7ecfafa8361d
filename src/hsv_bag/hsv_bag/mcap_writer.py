"""The MCAP writer: a closed file of chunks whose ends the caller decides, with every CRC.

The record layouts are :mod:`hsv_bag.mcap_format`'s. What it adds over a minimal writer, and
why:

* the caller decides where a chunk ends (:meth:`McapWriter.add_chunk`), so the run bags close a
  chunk every second of simulated time: a killed recorder loses at most that;
* chunks can come pre-batched (:meth:`McapWriter.add_chunks`): a pool compresses one batch while
  the caller encodes the next;
* the file is readable by :func:`hsv_bag.mcap_recover.scan` from the constructor on, and
  :meth:`McapWriter.finish_after_error` closes it in place after a failed write (disk full) by
  truncating it to its last complete chunk.

Compression of chunks: ``zstd`` (level 1, with chunk CRCs; rosbag2's own default is none, see
docs/bags.md) or none. Metadata records can also be written at :meth:`McapWriter.close`, after
the last chunk, as rosbag2 writes its final ``rosbag2`` record.
"""
from __future__ import annotations

import dataclasses
import os
import struct
import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import BinaryIO

from hsv_bag.mcap_format import (
    CHUNK_HEAD,
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE_INDEX,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    RECORD_HEAD,
    U16,
    U32,
    U64,
    Channel,
    ChunkIndex,
    Schema,
    channel_record,
    metadata_record,
    pack_string,
    record,
    schema_record,
    zstd,
)

LIBRARY = 'hsv_bag (MCAP spec v0)'
COMPRESSIONS = ('zstd', '')
ZSTD_LEVEL = 1        # fastest default level; see docs/bags.md for the measured ratio and cost


@dataclasses.dataclass
class _Stats:
    message_count: int = 0
    start: int = 0
    end: int = 0
    per_channel: dict[int, int] = dataclasses.field(default_factory=dict)


class McapWriter:
    """Write one MCAP file: schemas and channels first, then whole chunks, then :meth:`close`.

    The file is created with its header, schemas, channels and the given Metadata records and
    flushed to disk before the constructor returns, so it is readable by
    :func:`hsv_bag.mcap_recover.scan` from then on, whatever happens to the writing process.
    ``compression`` is 'zstd' or ''.
    """

    def __init__(self, path: Path | str, schemas: Sequence[Schema], channels: Sequence[Channel],
                 metadata: Sequence[tuple[str, Mapping[str, str]]] = (),
                 compression: str = 'zstd', profile: str = 'ros2') -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression {compression!r} is not allowed: allowed '
                             + ', '.join(repr(c) for c in COMPRESSIONS))
        self.path = Path(path)
        self.compression = compression
        self._compress = (lambda b: zstd().compress(b, ZSTD_LEVEL)) if compression else None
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
        head = bytearray(MAGIC + record(OP_HEADER, pack_string(profile) + pack_string(LIBRARY)))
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
        body = (CHUNK_HEAD.pack(start_ns, end_ns, size, crc)
                + pack_string(self.compression) + U64.pack(len(data)))
        chunk = RECORD_HEAD.pack(OP_CHUNK, len(body) + len(data)) + body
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
            rec = RECORD_HEAD.pack(OP_MESSAGE_INDEX, 6 + len(packed)) + U16.pack(cid) \
                + U32.pack(len(packed)) + packed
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

    def close(self, metadata: Sequence[tuple[str, Mapping[str, str]]] = ()) -> None:
        """``metadata`` records (after the last chunk), DataEnd, the summary and the footer;
        the file is then complete."""
        if self.closed:
            return
        self._finish(metadata)

    def finish_after_error(self, metadata: Sequence[tuple[str, Mapping[str, str]]] = ()
                           ) -> None:
        """Close a file whose last write failed (e.g. ENOSPC): truncate it to the last complete
        chunk and write ``metadata`` and the summary for what is there."""
        if self.closed:
            return
        self._file.truncate(self.good_size)
        self._file.seek(self.good_size)
        with open(self.path, 'rb') as f:
            self._crc = zlib.crc32(f.read(self.good_size))
        self._offset = self.good_size
        self._finish(metadata)

    def _finish(self, metadata: Sequence[tuple[str, Mapping[str, str]]] = ()) -> None:
        f = self._file
        if metadata:
            blob = bytearray()
            for name, items in metadata:
                rec = metadata_record(name, items)
                self._metadata_indexes.append((self._offset + len(blob), len(rec), name))
                blob += rec
            self._write(bytes(blob))
            self._offset += len(blob)
        self._write(record(OP_DATA_END, U32.pack(self._crc)))
        summary_start = self._offset + 13
        parts: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b''.join(schema_record(s) for s in self.schemas)),
            (OP_CHANNEL, b''.join(channel_record(c) for c in self.channels)),
            (OP_CHUNK_INDEX, b''.join(record(OP_CHUNK_INDEX, ci.body())
                                      for ci in self._chunk_indexes)),
            (OP_METADATA_INDEX, b''.join(record(OP_METADATA_INDEX, struct.pack('<QQ', o, n)
                                                + pack_string(name))
                                         for o, n, name in self._metadata_indexes)),
        ]
        st = self._stats
        counts = b''.join(U16.pack(c) + U64.pack(n) for c, n in sorted(st.per_channel.items()))
        stats_body = (struct.pack('<QHIIIIQQ', st.message_count, len(self.schemas),
                                  len(self.channels), 0, len(self._metadata_indexes),
                                  len(self._chunk_indexes), st.start, st.end)
                      + U32.pack(len(counts)) + counts)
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
        crc = zlib.crc32(tail + RECORD_HEAD.pack(OP_FOOTER, 20) + footer_fields)
        self._write(tail + record(OP_FOOTER, footer_fields + U32.pack(crc)) + MAGIC)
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
