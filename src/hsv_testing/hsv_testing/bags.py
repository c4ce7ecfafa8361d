"""Broken copies of a good bag, for the tests of every tool that reads bags (ROS-free).

Each kind is a way a bag is found broken in practice, with the text every tool's one-line error
must contain (:data:`BROKEN_KINDS`); :func:`broken_copy` makes one::

    path, needle = broken_copy('chunk_byte', good_bag, tmp_path / 'broken')
    with pytest.raises(BagError, match=re.escape(needle)):
        open_bag(path)

* ``truncated``: the file cut in half (a copy interrupted, a disk full before closing);
* ``unclosed``: the file ends after its last complete chunk (a recorder killed by SIGKILL);
* ``no_metadata``: ``metadata.yaml`` deleted;
* ``garbage``: the file overwritten with bytes that are not MCAP;
* ``corrupt``: 256 random bytes written in the middle of the file;
* ``flipped``: one bit of one float flipped inside a message of an uncompressed chunk;
* ``chunk_byte``: one byte changed in the middle of the records of the bag's middle chunk; the
  error must name that chunk: its number, the count and its messages' log-time range, filled
  in from the chunk's own header (``chunk 13 of 25 (log time 12-12.99 s``).

The places to break are found by reading the file's records as the MCAP specification frames
them (https://mcap.dev/spec), independently of the writer and the reader under test.
"""
from __future__ import annotations

import random
import shutil
import struct
from collections.abc import Iterator
from decimal import Decimal
from pathlib import Path

__all__ = ['BROKEN_KINDS', 'broken_copy']

BROKEN_KINDS = {
    'truncated': 'it was not closed', 'unclosed': 'it was not closed',
    'no_metadata': 'has no metadata.yaml', 'garbage': 'is not an MCAP file',
    'corrupt': 'rebuild it with', 'flipped': 'CRC mismatch',
    'chunk_byte': 'chunk {number} of {count} (log time {start}-{end} s',
}

# The MCAP specification's framing: magic, then records of (opcode u8, length u64, body); a
# Chunk's body starts with message start time, end time, uncompressed size (u64 each) and
# uncompressed CRC (u32), then compression (u32-prefixed string) and records (u64-prefixed).
_MAGIC_SIZE = 8
_RECORD = struct.Struct('<BQ')
_CHUNK = struct.Struct('<QQQI')
_OP_MESSAGE_INDEX, _OP_CHUNK, _OP_DATA_END = 0x07, 0x06, 0x0F


def broken_copy(kind: str, good_bag: Path, path: Path) -> tuple[Path, str]:
    """Copy the bag directory ``good_bag`` to ``path`` and break it as ``kind`` says (a key of
    :data:`BROKEN_KINDS`); returns (path, the text the tools' error must contain)."""
    needle = BROKEN_KINDS[kind]
    shutil.copytree(good_bag, path)
    (file,) = path.glob('*.mcap')
    data = bytearray(file.read_bytes())
    if kind == 'truncated':
        data = data[:len(data) // 2]
    elif kind == 'unclosed':
        if not _chunks(bytes(data)):
            raise ValueError('the bag has no chunk to keep')
        data = data[:_end_of_last_chunk(bytes(data))]
    elif kind == 'no_metadata':
        (path / 'metadata.yaml').unlink()
    elif kind == 'garbage':
        data = bytearray(bytes(range(256)) * 20)
    elif kind == 'corrupt':
        rng = random.Random(0)
        mid = len(data) // 2
        data[mid:mid + 256] = bytes(rng.randrange(256) for _ in range(256))
    elif kind == 'flipped':
        pos = _a_float_in_a_message(bytes(data))
        data[pos] ^= 0x10
    elif kind == 'chunk_byte':
        chunks = _chunks(bytes(data))
        number = len(chunks) // 2 + 1
        pos, start_ns, end_ns = chunks[number - 1]
        data[pos] ^= 0xFF
        needle = needle.format(number=number, count=len(chunks), start=_seconds(start_ns),
                               end=_seconds(end_ns))
    else:
        raise ValueError(kind)
    file.write_bytes(bytes(data))
    return path, needle


def _seconds(t_ns: int) -> str:
    """A log time as the tools print it: exact seconds, no trailing zeros ('12.99', '12')."""
    return format(Decimal(t_ns).scaleb(-9).normalize(), 'f')


def _records(data: bytes) -> Iterator[tuple[int, int, int]]:
    """(offset, opcode, body length) of each complete record of the data section, in file
    order, up to its Data End record."""
    pos = _MAGIC_SIZE
    while pos + _RECORD.size <= len(data):
        op, length = _RECORD.unpack_from(data, pos)
        if op == _OP_DATA_END or pos + _RECORD.size + length > len(data):
            return
        yield pos, op, length
        pos += _RECORD.size + length


def _chunk_records(data: bytes, pos: int) -> tuple[int, int, str]:
    """(offset of the stored records, their length, compression) of the chunk at ``pos``."""
    at = pos + _RECORD.size + _CHUNK.size
    n = int.from_bytes(data[at:at + 4], 'little')
    compression = data[at + 4:at + 4 + n].decode()
    at += 4 + n
    return at + 8, int.from_bytes(data[at:at + 8], 'little'), compression


def _chunks(data: bytes) -> list[tuple[int, int, int]]:
    """(offset of the middle byte of its stored records, message start and end time [ns]) of
    every chunk, in file order, read from the chunk records themselves."""
    out = []
    for pos, op, _length in _records(data):
        if op == _OP_CHUNK:
            start, end, _size, _crc = _CHUNK.unpack_from(data, pos + _RECORD.size)
            records, stored, _compression = _chunk_records(data, pos)
            out.append((records + stored // 2, start, end))
    return out


def _end_of_last_chunk(data: bytes) -> int:
    """Offset just after the last chunk and its message indexes (where a killed writer
    stopped)."""
    end = _MAGIC_SIZE
    for pos, op, length in _records(data):
        if op in (_OP_CHUNK, _OP_MESSAGE_INDEX):
            end = pos + _RECORD.size + length
    return end


def _a_float_in_a_message(data: bytes) -> int:
    """A byte of the last double of the first message of the first chunk (uncompressed)."""
    for pos, op, _length in _records(data):
        if op == _OP_CHUNK:
            records, _stored, compression = _chunk_records(data, pos)
            if compression:
                raise ValueError('flipped needs an uncompressed bag')
            _op, length = _RECORD.unpack_from(data, records)
            return records + _RECORD.size + length - 3     # inside the message's last double
    raise ValueError('no chunk')
