"""Broken copies of a good bag, for the tests of every tool that reads bags (test helpers).

Each kind is a way a bag is found broken in practice, with the text every tool's one-line error
must contain:

* ``truncated``: the file cut in half (a copy interrupted, a disk full before closing);
* ``unclosed``: the file ends after its last complete chunk (a recorder killed by SIGKILL);
* ``no_metadata``: ``metadata.yaml`` deleted;
* ``garbage``: the file overwritten with bytes that are not MCAP;
* ``corrupt``: 256 random bytes written in the middle of the file;
* ``flipped``: one bit of one float flipped inside a message of an uncompressed chunk;
* ``chunk_byte``: one byte changed in the middle of the records of the bag's middle chunk; the
  error must name that chunk: its number, the count and its messages' log-time range, filled
  in from the chunk's own header (``chunk 13 of 25 (log time 12-12.99 s``).
"""
from __future__ import annotations

import random
import shutil
from pathlib import Path

BROKEN_KINDS = {
    'truncated': 'it was not closed', 'unclosed': 'it was not closed',
    'no_metadata': 'has no metadata.yaml', 'garbage': 'is not an MCAP file',
    'corrupt': 'rebuild it with', 'flipped': 'CRC mismatch',
    'chunk_byte': 'chunk {number} of {count} (log time {start}-{end} s',
}


def broken_copy(kind: str, good_bag: Path, path: Path) -> tuple[Path, str]:
    """Copy ``good_bag`` to ``path`` and break it; returns (path, expected error text)."""
    from hsv_bag import mcap

    needle = BROKEN_KINDS[kind]
    shutil.copytree(good_bag, path)
    (file,) = path.glob('*.mcap')
    data = bytearray(file.read_bytes())
    if kind == 'truncated':
        data = data[:len(data) // 2]
    elif kind == 'unclosed':
        found = mcap.scan(file)
        if not found.chunks:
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
        needle = needle.format(number=number, count=len(chunks),
                               start=mcap.seconds_text(start_ns), end=mcap.seconds_text(end_ns))
    else:
        raise ValueError(kind)
    file.write_bytes(bytes(data))
    return path, needle


def _chunks(data: bytes) -> list[tuple[int, int, int]]:
    """(offset of the middle byte of its stored records, message start and end time [ns]) of
    every chunk, in file order, read from the chunk records themselves."""
    from hsv_bag import mcap

    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = mcap._REC.unpack_from(data, pos)
        if op == mcap.OP_CHUNK:
            body = pos + 9
            start, end, _size, _crc = mcap._CHUNK_HEAD.unpack_from(data, body)
            at = body + mcap._CHUNK_HEAD.size
            at += 4 + int.from_bytes(data[at:at + 4], 'little')            # compression
            stored = int.from_bytes(data[at:at + 8], 'little')
            out.append((at + 8 + stored // 2, start, end))
        elif op == mcap.OP_DATA_END:
            break
        pos += 9 + length
    return out


def _end_of_last_chunk(data: bytes) -> int:
    """Offset just after the last chunk and its message indexes (where a killed writer
    stopped)."""
    from hsv_bag import mcap

    pos, end = 8, 8
    while pos + 9 <= len(data):
        op, length = mcap._REC.unpack_from(data, pos)
        nxt = pos + 9 + length
        if op == mcap.OP_CHUNK or op == mcap.OP_MESSAGE_INDEX:
            end = nxt
        elif op == mcap.OP_DATA_END:
            break
        pos = nxt
    return end


def _a_float_in_a_message(data: bytes) -> int:
    """A byte of the last double of the first message of the first uncompressed chunk."""
    from hsv_bag import mcap

    pos = 8
    while pos + 9 <= len(data):
        op, length = mcap._REC.unpack_from(data, pos)
        if op == mcap.OP_CHUNK:
            body = data[pos + 9:pos + 9 + length]
            head = mcap._CHUNK_HEAD.size
            comp_len = int.from_bytes(body[head:head + 4], 'little')
            if comp_len != 0:
                raise ValueError('flipped needs an uncompressed bag')
            records = pos + 9 + head + 4 + 8
            _op, rec_len = mcap._REC.unpack_from(data, records)
            return records + 9 + rec_len - 3          # inside the message's last double
        pos += 9 + length
    raise ValueError('no chunk')
