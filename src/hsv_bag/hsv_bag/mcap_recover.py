"""Recovery of an MCAP file: read without its summary, rewritten closed.

:func:`scan` reads a file from its start (a writer killed by SIGKILL, a power cut, a file
truncated or with corrupt bytes in the middle) chunk by chunk, skipping chunks whose CRC fails
and resynchronising on the next intact chunk; :func:`rewrite` builds a closed file from what it
found. The bag-level recovery (``metadata.yaml`` too) is :func:`hsv_bag.recover.recover`.
"""
from __future__ import annotations

import dataclasses
import struct
from collections.abc import Sequence
from pathlib import Path

from hsv_bag.mcap_format import (
    CHUNK_HEAD,
    KNOWN_OPS,
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_HEADER,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
    RECORD_HEAD,
    Buf,
    Channel,
    McapError,
    Schema,
    iter_chunk_messages,
    iter_records,
    parse_channel,
    parse_chunk,
    parse_schema,
)
from hsv_bag.mcap_writer import McapWriter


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
        op, length = RECORD_HEAD.unpack_from(data, pos)
        end = pos + 9 + length
        if op not in KNOWN_OPS or end > n:
            nxt = _next_chunk(data, pos + 1)
            what = 'cut off' if op in KNOWN_OPS else 'corrupt'
            res.dropped.append(f'bytes {pos}..{(nxt or n) - 1} ({what})')
            if nxt is None:
                break
            pos = nxt
            continue
        body = data[pos + 9:end]
        try:
            b = Buf(body, f'{path} at byte {pos}')
            if op == OP_HEADER:
                res.profile = b.string()
            elif op == OP_SCHEMA:
                res.schemas.append(parse_schema(b))
            elif op == OP_CHANNEL:
                res.channels.append(parse_channel(b))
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
            _op, length = RECORD_HEAD.unpack_from(data, pos)
            end = pos + 9 + length
            if end <= len(data) and length >= CHUNK_HEAD.size + 12:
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
    for pos, op, body in iter_records(records, 'chunk'):
        if op == OP_MESSAGE:
            cid, _seq, log = struct.unpack_from('<HIQ', body)
            out.setdefault(cid, []).append((log, pos))
    return out


def rewrite(found: ScanResult, out_path: Path | str, compression: str = 'zstd',
            drop_metadata: Sequence[str] = (), close: bool = True) -> McapWriter:
    """A file at ``out_path`` with everything :func:`scan` found but the metadata records
    named in ``drop_metadata``; closed unless ``close`` is false (the caller then closes it,
    e.g. with a rebuilt metadata record)."""
    seen_s: dict[int, Schema] = {s.id: s for s in found.schemas}
    seen_c: dict[int, Channel] = {c.id: c for c in found.channels}
    w = McapWriter(out_path, list(seen_s.values()), list(seen_c.values()),
                   [m for m in found.metadata if m[0] not in drop_metadata],
                   compression, found.profile or 'ros2')
    for records, start, end in found.chunks:
        w.add_chunk(records, chunk_index(records), start, end)
    if close:
        w.close()
    return w
