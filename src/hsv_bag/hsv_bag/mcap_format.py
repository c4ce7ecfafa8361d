"""MCAP records as rosbag2 writes them: what the writer and the readers share.

The format is the MCAP specification (https://mcap.dev/spec, version 0): the magic
``\\x89MCAP0\\r\\n``, then records of ``opcode (u8), length (u64), body``; little-endian
integers, strings and byte arrays with a u32 length prefix (u64 for a chunk's records), maps
with a u32 byte-length prefix. The package writes what ``rosbag2_storage_mcap`` writes for the
``ros2`` profile: Header, Schemas (``ros2msg``), Channels (``cdr``, with
``offered_qos_profiles`` and ``topic_type_hash`` metadata), Metadata records, Chunks of messages
with their MessageIndex records, then DataEnd and a summary (schemas, channels, chunk indexes,
metadata indexes, statistics, summary offsets) and the Footer.

Every Chunk carries the CRC32 of its uncompressed records, DataEnd the CRC of the data section
and the Footer the CRC of the summary: one flipped bit anywhere is an error, never silently
wrong data. The roles:

* this module: opcodes, record layouts, the records both sides encode or parse (schemas,
  channels, chunk indexes), chunk decompression and its CRC check;
* :mod:`hsv_bag.mcap_writer`  :class:`~hsv_bag.mcap_writer.McapWriter`, chunks whose ends the
  caller decides (a run bag closes one every second of simulated time);
* :mod:`hsv_bag.mcap_reader`  :class:`~hsv_bag.mcap_reader.McapReader`, a closed file read
  through its summary, every CRC checked;
* :mod:`hsv_bag.mcap_scan`    the compiled record scanner of the fast array path;
* :mod:`hsv_bag.mcap_recover` a file read without its summary (killed writer, truncated or
  corrupt bytes) and rewritten closed.
"""
from __future__ import annotations

import dataclasses
import struct
import zlib
from collections.abc import Iterator, Mapping

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL = 0x01, 0x02, 0x03, 0x04
OP_MESSAGE, OP_CHUNK = 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F
KNOWN_OPS = frozenset(range(0x01, 0x10))
RECORD_HEAD = struct.Struct('<BQ')             # opcode, length
MESSAGE_HEADER = struct.Struct('<BQHIQQ')      # a whole Message record before its data
MESSAGE_FIXED = 22                             # Message body bytes before the data
CHUNK_HEAD = struct.Struct('<QQQI')            # start, end, uncompressed size, uncompressed CRC
U16, U32, U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


class McapError(ValueError):
    """An MCAP file is not readable as written: the message is one line."""


class NotClosedError(McapError):
    """The file has no summary and footer: the writer did not close it."""


def zstd():
    try:
        from backports import zstd
    except ImportError:  # Python >= 3.14
        from compression import zstd  # type: ignore[no-redef]
    return zstd


def pack_string(text: str) -> bytes:
    data = text.encode()
    return U32.pack(len(data)) + data


def pack_map(items: Mapping[str, str]) -> bytes:
    body = b''.join(pack_string(k) + pack_string(v) for k, v in items.items())
    return U32.pack(len(body)) + body


def record(op: int, body: bytes) -> bytes:
    return RECORD_HEAD.pack(op, len(body)) + body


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
        offsets = b''.join(U16.pack(c) + U64.pack(o)
                           for c, o in self.message_index_offsets.items())
        return (struct.pack('<QQQQ', self.message_start_time, self.message_end_time,
                            self.chunk_start_offset, self.chunk_length)
                + U32.pack(len(offsets)) + offsets + U64.pack(self.message_index_length)
                + pack_string(self.compression)
                + struct.pack('<QQ', self.compressed_size, self.uncompressed_size))


def schema_record(s: Schema) -> bytes:
    return record(OP_SCHEMA, U16.pack(s.id) + pack_string(s.name) + pack_string(s.encoding)
                  + U32.pack(len(s.data)) + s.data)


def channel_record(c: Channel) -> bytes:
    return record(OP_CHANNEL, U16.pack(c.id) + U16.pack(c.schema_id) + pack_string(c.topic)
                  + pack_string(c.message_encoding) + pack_map(c.metadata))


def metadata_record(name: str, items: Mapping[str, str]) -> bytes:
    return record(OP_METADATA, pack_string(name) + pack_map(items))


# ---------------------------------------------------------------------------------------------
# Parsing


class Buf:
    """A record body read field by field; a field past its end is an :class:`McapError`."""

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
        return U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return U64.unpack(self.take(8))[0]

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


def parse_schema(b: Buf) -> Schema:
    sid = b.u16()
    name, enc = b.string(), b.string()
    return Schema(sid, name, enc, b.take(b.u32()))


def parse_channel(b: Buf) -> Channel:
    cid, sid = b.u16(), b.u16()
    topic, enc = b.string(), b.string()
    return Channel(cid, sid, topic, enc, b.smap())


def parse_chunk_index(b: Buf) -> ChunkIndex:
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


def iter_records(data: bytes, where: str) -> Iterator[tuple[int, int, bytes]]:
    """(offset, opcode, body) of the records of ``data`` (a chunk's or a section's bytes)."""
    pos, n = 0, len(data)
    while pos < n:
        if pos + 9 > n:
            raise McapError(f'{where}: a record header at byte {pos} is cut off')
        op, length = RECORD_HEAD.unpack_from(data, pos)
        if op not in KNOWN_OPS or pos + 9 + length > n:
            raise McapError(f'{where}: malformed record at byte {pos} (opcode {op:#x}, length '
                            f'{length})')
        yield pos, op, data[pos + 9:pos + 9 + length]
        pos += 9 + length


def decompress(compression: str, data: bytes, size: int, where: str) -> bytes:
    if compression == 'zstd':
        try:
            out = zstd().decompress(data)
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
    b = Buf(body, where)
    start, end, usize, crc = CHUNK_HEAD.unpack(b.take(CHUNK_HEAD.size))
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
    for _pos, op, body in iter_records(records, where):
        if op == OP_MESSAGE:
            if len(body) < MESSAGE_FIXED:
                raise McapError(f'{where}: a message record is too short')
            cid, _seq, log, pub = struct.unpack_from('<HIQQ', body)
            yield cid, log, pub, body[MESSAGE_FIXED:]
