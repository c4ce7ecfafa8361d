"""The MCAP reader: a closed file through its summary, every CRC checked, messages in file order.

A file without its summary and footer is a :class:`~hsv_bag.mcap_format.NotClosedError`
(:mod:`hsv_bag.mcap_recover` reads such a file from its start). Every error names the file and,
for a chunk, the chunk (:meth:`McapReader.chunk_where`), plus the caller's hint of what to do.
"""
from __future__ import annotations

import dataclasses
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from hsv_bag.mcap_format import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    RECORD_HEAD,
    U32,
    Buf,
    Channel,
    ChunkIndex,
    McapError,
    NotClosedError,
    Schema,
    iter_chunk_messages,
    iter_records,
    parse_channel,
    parse_chunk,
    parse_chunk_index,
    parse_schema,
    seconds_text,
)
from hsv_bag.mcap_scan import chunk_messages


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
            for _pos, op, body in iter_records(summary, where):
                b = Buf(body, where)
                if op == OP_SCHEMA:
                    s = parse_schema(b)
                    schemas[s.id] = s
                elif op == OP_CHANNEL:
                    c = parse_channel(b)
                    channels[c.id] = c
                elif op == OP_CHUNK_INDEX:
                    chunks.append(parse_chunk_index(b))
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
                    profile = Buf(f.read(RECORD_HEAD.unpack(head)[1]), where).string()
                for off, length, name in meta_index:
                    f.seek(off)
                    raw = f.read(length)
                    if len(raw) != length or raw[0] != OP_METADATA:
                        raise McapError(f'metadata record {name!r} at byte {off} is missing')
                    b = Buf(raw[9:], where)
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
                    found = chunk_messages(records, channel_ids, self.chunk_where(ci))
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
        (crc,) = U32.unpack_from(data, end + 9)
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
