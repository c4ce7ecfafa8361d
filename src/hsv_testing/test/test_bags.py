"""hsv_testing.bags on a bag written by hand here (MCAP framing of the specification): each
kind breaks the place it names, and the chunk's needle is filled from the chunk's header."""
from __future__ import annotations

import struct

import pytest

from hsv_testing.bags import BROKEN_KINDS, broken_copy

MAGIC = b'\x89MCAP0\r\n'
T0, T1, T2 = 500_000_000, 1_500_000_000, 2_000_000_000     # chunk start times [ns]


def _record(op: int, body: bytes) -> bytes:
    return struct.pack('<BQ', op, len(body)) + body


def _message(t_ns: int, payload: bytes) -> bytes:
    return _record(0x05, struct.pack('<HIQQ', 1, 0, t_ns, t_ns) + payload)


def _chunk(start: int, end: int, records: bytes, compression: bytes = b'') -> bytes:
    return _record(0x06, struct.pack('<QQQI', start, end, len(records), 0)
                   + struct.pack('<I', len(compression)) + compression
                   + struct.pack('<Q', len(records)) + records)


def _write_bag(directory, compression=b''):
    directory.mkdir()
    (directory / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    chunks = [_chunk(t, t + 490_000_000, _message(t, bytes(range(16))) + _message(t + 1, b'x' * 8),
                     compression) for t in (T0, T1, T2)]
    index = _record(0x07, b'\0' * 12)
    data = MAGIC + _record(0x01, b'\0' * 8)
    offsets = []
    for chunk in chunks:
        offsets.append(len(data))
        data += chunk + index
    end_of_data = len(data)
    data += _record(0x0F, b'\0' * 4) + _record(0x02, b'\0' * 20) + MAGIC
    (directory / 'bag_0.mcap').write_bytes(data)
    return directory, data, offsets, end_of_data


def _diff(a: bytes, b: bytes) -> list[int]:
    return [i for i, (x, y) in enumerate(zip(a, b)) if x != y]


def test_unclosed_ends_after_the_last_chunk_and_its_index(tmp_path):
    good, data, _offsets, end_of_data = _write_bag(tmp_path / 'good')
    path, needle = broken_copy('unclosed', good, tmp_path / 'broken')
    assert (path / 'bag_0.mcap').read_bytes() == data[:end_of_data]
    assert needle == BROKEN_KINDS['unclosed']
    assert (good / 'bag_0.mcap').read_bytes() == data           # the original is untouched


def test_chunk_byte_changes_the_middle_chunk_and_names_it(tmp_path):
    good, data, offsets, _end = _write_bag(tmp_path / 'good')
    path, needle = broken_copy('chunk_byte', good, tmp_path / 'broken')
    assert needle == 'chunk 2 of 3 (log time 1.5-1.99 s'
    (changed,) = _diff(data, (path / 'bag_0.mcap').read_bytes())
    records = offsets[1] + 9 + 28 + 4 + 8                        # the 2nd chunk's records
    assert records <= changed < offsets[2]


def test_flipped_changes_one_bit_in_the_first_messages_last_double(tmp_path):
    good, data, offsets, _end = _write_bag(tmp_path / 'good')
    path, needle = broken_copy('flipped', good, tmp_path / 'broken')
    broken = (path / 'bag_0.mcap').read_bytes()
    (changed,) = _diff(data, broken)
    first_message_end = offsets[0] + 9 + 28 + 4 + 8 + len(_message(T0, bytes(range(16))))
    assert first_message_end - 8 <= changed < first_message_end
    assert data[changed] ^ broken[changed] == 0x10 and needle == 'CRC mismatch'


def test_flipped_needs_an_uncompressed_chunk(tmp_path):
    good, *_ = _write_bag(tmp_path / 'good', compression=b'zstd')
    with pytest.raises(ValueError, match='uncompressed'):
        broken_copy('flipped', good, tmp_path / 'broken')


@pytest.mark.parametrize('kind', ['truncated', 'garbage', 'corrupt'])
def test_the_file_kinds_change_the_file(kind, tmp_path):
    good, data, *_ = _write_bag(tmp_path / 'good')
    path, needle = broken_copy(kind, good, tmp_path / kind)
    broken = (path / 'bag_0.mcap').read_bytes()
    assert broken != data and not broken.startswith(data) and needle == BROKEN_KINDS[kind]
    if kind == 'truncated':
        assert broken == data[:len(data) // 2]


def test_no_metadata_and_an_unknown_kind(tmp_path):
    good, *_ = _write_bag(tmp_path / 'good')
    path, _needle = broken_copy('no_metadata', good, tmp_path / 'no_metadata')
    assert not (path / 'metadata.yaml').exists() and (path / 'bag_0.mcap').is_file()
    with pytest.raises(KeyError):
        broken_copy('melted', good, tmp_path / 'melted')
