"""Run bags as rosbag2 writes them: MCAP records checked by an independent reader (the `mcap`
library, validating every CRC) and by rosbags, log-time order and indexes as `mcap doctor`
checks them, metadata version 9 as Jazzy writes it, crash safety and recovery, and one-line
errors for every way a bag is found broken.
"""
from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from hsv_bag import mcap
from hsv_bag.rosbag2 import BagError, open_bag, recover, verify
from hsv_bag.runbag import CHUNK_PERIOD_NS, RunBagWriter, load_run
from hsv_bag.testing import BROKEN_KINDS, broken_copy
from hsv_msgs_py import topics as T

SAMPLES = 2500                    # 25 s at 100 Hz: 25 one-second chunks
PERIOD_NS = 10_000_000


def _sample(k: int) -> list[tuple[str, bytes]]:
    t = k * PERIOD_NS
    return [(T.CLOCK.name, T.CLOCK_CODEC.encode(t)),
            (T.MEASURED.name, T.MEASURED_CODEC.encode(t, (0.01 * k, 0.001), (1e-3 * k, 0.0))),
            (T.TRUE_STATE.name, T.TRUE_STATE_CODEC.encode(
                t, [k * 0.5 + i for i in range(len(T.TRUE_STATE_FIELDS))]))]


TOPICS = (T.CLOCK, T.MEASURED, T.TRUE_STATE)


def _write(path: Path, compression: str = 'zstd', per_sample: bool = True) -> list:
    msgs = []
    with RunBagWriter(path, {'hsv.run': 'scenario: test\n'}, TOPICS,
                      compression=compression) as bag:
        if per_sample:
            for k in range(SAMPLES):
                items = _sample(k)
                bag.write_sample(k * PERIOD_NS, items)
        else:
            t = np.arange(SAMPLES, dtype=np.int64) * PERIOD_NS
            cols = [np.frombuffer(b''.join(_sample(k)[j][1] for k in range(SAMPLES)),
                                  np.uint8).reshape(SAMPLES, -1) for j in range(3)]
            bag.write_run(t, [(TOPICS[j].name, cols[j]) for j in range(3)])
    for k in range(SAMPLES):
        msgs += [('/' + n.lstrip('/'), k * PERIOD_NS, raw) for n, raw in _sample(k)]
    return msgs


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('bags')
    out = {}
    for name, comp, per_sample in (('zstd', 'zstd', True), ('plain', '', True),
                                   ('run', 'zstd', False)):
        out[name] = root / name
        out[name + '_msgs'] = _write(out[name], comp, per_sample)
    return out


def test_per_sample_and_whole_run_writers_write_the_same_bytes(bags):
    assert (bags['zstd'] / 'bag.mcap').read_bytes() == (bags['run'] / 'bag.mcap').read_bytes()


def test_our_reader_returns_every_message_in_order(bags):
    for name in ('zstd', 'plain'):
        assert list(open_bag(bags[name]).iter_raw()) == bags[name + '_msgs']
        verify(bags[name])


def test_the_mcap_library_reads_it_and_every_crc_checks(bags):
    from mcap.reader import make_reader

    for name in ('zstd', 'plain'):
        with open(bags[name] / 'bag.mcap', 'rb') as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            assert summary.statistics.message_count == 3 * SAMPLES
            assert len(summary.chunk_indexes) == SAMPLES * PERIOD_NS // CHUNK_PERIOD_NS
            got = [(ch.topic, m.log_time, m.data) for _s, ch, m in
                   reader.iter_messages(log_time_order=False)]
            assert reader.get_header().profile == 'ros2'
        assert got == bags[name + '_msgs']
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['reliability'] == \
                'reliable'
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}


def doctor(path: Path) -> list[str]:
    """What `mcap doctor` checks, with the mcap library's own record reader (an independent
    parser): log times non-decreasing in file order, each chunk's time bounds, every message
    index entry pointing at its message, statistics and chunk indexes matching the data."""
    from mcap.records import Chunk, ChunkIndex, Message, MessageIndex, Statistics
    from mcap.stream_reader import StreamReader, breakup_chunk

    problems = []
    last = -1
    counts: dict[int, int] = {}
    chunks, chunk_indexes, stats = [], [], None
    with open(path, 'rb') as f:
        for rec in StreamReader(f, validate_crcs=True, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                msgs = [r for r in breakup_chunk(rec, validate_crc=True) if isinstance(r, Message)]
                chunks.append(rec)
                times = [m.log_time for m in msgs]
                if times and (min(times) != rec.message_start_time
                              or max(times) != rec.message_end_time):
                    problems.append(f'chunk time bounds {rec.message_start_time}.. do not match')
                for m in msgs:
                    if m.log_time < last:
                        problems.append(f'log_time {m.log_time} is less than the latest {last}')
                    last = max(last, m.log_time)
                    counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
            elif isinstance(rec, MessageIndex):
                records = breakup_chunk(chunks[-1], validate_crc=True)
                by_offset = {}
                pos = 0
                data = mcap.decompress(chunks[-1].compression, chunks[-1].data,
                                       chunks[-1].uncompressed_size, 'doctor')
                for op_pos, _op, body in mcap._records(data, 'doctor'):
                    by_offset[op_pos] = body
                del records, pos
                for log_time, offset in rec.records:
                    body = by_offset.get(offset)
                    if body is None or int.from_bytes(body[:2], 'little') != rec.channel_id \
                            or int.from_bytes(body[6:14], 'little') != log_time:
                        problems.append(f'message index entry ({log_time}, {offset}) is wrong')
            elif isinstance(rec, ChunkIndex):
                chunk_indexes.append(rec)
            elif isinstance(rec, Statistics):
                stats = rec
    if stats is None or dict(stats.channel_message_counts) != counts:
        problems.append('statistics do not match the messages')
    if len(chunk_indexes) != len(chunks):
        problems.append('chunk indexes do not match the chunks')
    return problems


def test_doctor_is_clean(bags):
    for name in ('zstd', 'plain'):
        assert doctor(bags[name] / 'bag.mcap') == []


def test_rosbags_reads_it_as_a_rosbag2_bag(bags):
    from rosbags.highlevel import AnyReader

    with AnyReader([bags['zstd']]) as reader:
        assert reader.message_count == 3 * SAMPLES
        conn = next(c for c in reader.connections if c.topic == '/hsv/measured')
        _c, t, raw = next(m for m in reader.messages(connections=[conn]))
        msg = reader.deserialize(raw, conn.msgtype)
        assert list(msg.name) == ['pitch', 'elevator'] and t == 0


def test_metadata_is_rosbag2_version_9_for_jazzy(bags):
    info = yaml.safe_load((bags['zstd'] / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy' and info['message_count'] == 3 * SAMPLES
    names = [t['topic_metadata']['name'] for t in info['topics_with_message_count']]
    assert names == ['/clock', '/hsv/measured', '/hsv/true_state']     # fully qualified
    qos = info['topics_with_message_count'][1]['topic_metadata']['offered_qos_profiles']
    assert qos == [T.qos_rosbag2(T.QOS_LOOP)]
    assert info['duration']['nanoseconds'] == (SAMPLES - 1) * PERIOD_NS
    assert info['custom_data'] == {'hsv.run': 'scenario: test\n'}


def test_compression_is_real_and_chunks_hold_one_second(bags):
    zstd = (bags['zstd'] / 'bag.mcap').stat().st_size
    plain = (bags['plain'] / 'bag.mcap').stat().st_size
    assert zstd < plain / 2
    chunks = open_bag(bags['plain']).reader.contents.chunks
    assert all(c.message_end_time - c.message_start_time < CHUNK_PERIOD_NS for c in chunks)


def test_writer_refuses_an_existing_path(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(BagError, match='exists already'):
        RunBagWriter(tmp_path / 'bag', {}, TOPICS)


def test_a_bag_exists_only_complete_and_is_readable_from_its_first_instant(tmp_path):
    bag = RunBagWriter(tmp_path / 'bag', {'hsv.run': 'x: 1\n'}, TOPICS)
    assert sorted(p.name for p in (tmp_path / 'bag').iterdir()) == ['.reserve', 'bag.mcap',
                                                                     'metadata.yaml']
    assert not list(tmp_path.glob('.bag.*'))            # the temporary name is gone
    # Killed now, before a message: recover gives an empty, closed bag with the custom data.
    r = recover(tmp_path / 'bag', tmp_path / 'rec')
    assert r.messages == 0 and open_bag(tmp_path / 'rec').custom_data['hsv.run'] == 'x: 1\n'
    bag.close()
    assert open_bag(tmp_path / 'bag').reader.contents.message_count == 0


@pytest.mark.parametrize('kind', sorted(BROKEN_KINDS))
def test_broken_bags_are_one_line_errors_naming_the_fix(kind, bags, tmp_path):
    path, needle = broken_copy(kind, bags['plain'], tmp_path / kind)
    with pytest.raises(BagError) as err:
        verify(path)
        list(open_bag(path).iter_raw())
    text = str(err.value)
    assert '\n' not in text and needle in text, text
    if kind != 'garbage':
        assert 'scripts/recover.sh' in text


def test_a_flipped_bit_is_caught_by_every_reader_path(bags, tmp_path):
    path, _ = broken_copy('flipped', bags['plain'], tmp_path / 'flipped')
    with pytest.raises(BagError, match='CRC mismatch'):
        list(open_bag(path).iter_raw())
    with pytest.raises(BagError, match='CRC mismatch'):
        load_run(path)


@pytest.mark.parametrize('name', ['plain', 'zstd'])
def test_a_changed_byte_in_a_chunk_names_the_file_and_the_chunk(name, bags, tmp_path):
    """One byte changed inside the middle chunk, number 13 of 25 (the messages of t = 12 ..
    12.99 s): opening the bag (the data section's CRC), verifying it and each way of reading
    its chunks name the file and that chunk by its number and its log-time range."""
    path, needle = broken_copy('chunk_byte', bags[name], tmp_path / name)
    assert needle == 'chunk 13 of 25 (log time 12-12.99 s'
    file = str(path / 'bag.mcap')
    for check in (open_bag, verify):
        with pytest.raises(BagError) as err:
            check(path)
        text = str(err.value)
        assert '\n' not in text and text.startswith(file + ': ' + needle), text
        assert 'scripts/recover.sh' in text
    reader = mcap.McapReader(file)                      # reading without the data-section check
    for read in (reader.verify, lambda: list(reader.iter_messages()), reader.message_arrays):
        with pytest.raises(mcap.McapError) as err:
            read()
        assert str(err.value).startswith(file + ': ' + needle), str(err.value)


def test_a_changed_byte_outside_the_chunks_is_said_to_be_there(bags, tmp_path):
    """A byte changed in a message index (between two chunks): every chunk checks out, so the
    data section's CRC error says the change is outside the chunks."""
    path = tmp_path / 'index'
    shutil.copytree(bags['plain'], path)
    file = path / 'bag.mcap'
    ci = mcap.McapReader(file).chunks_in_file_order[12]
    data = bytearray(file.read_bytes())
    data[min(ci.message_index_offsets.values()) + 9 + 6 + 3] ^= 0x01    # a log time in it
    file.write_bytes(bytes(data))
    with pytest.raises(BagError, match='data section CRC mismatch .* outside its chunks') as err:
        open_bag(path)
    assert str(err.value).startswith(str(file)) and 'scripts/recover.sh' in str(err.value)


@pytest.mark.parametrize('kind', ['unclosed', 'corrupt', 'truncated'])
def test_recover_keeps_every_intact_chunk(kind, bags, tmp_path):
    path, _ = broken_copy(kind, bags['zstd'], tmp_path / kind)
    r = recover(path, tmp_path / 'rec')
    good = bags['zstd_msgs']
    got = list(verify(tmp_path / 'rec').iter_raw())
    per_chunk = 3 * CHUNK_PERIOD_NS // PERIOD_NS
    assert len(got) == r.messages and len(got) % per_chunk == 0
    assert set(got) <= set(good)                        # nothing invented
    expected_lost = {'unclosed': 0, 'corrupt': 2, 'truncated': len(good) // 2 + per_chunk}
    assert len(good) - len(got) <= expected_lost[kind] * per_chunk if kind == 'corrupt' \
        else len(good) - len(got) <= expected_lost[kind]
    assert doctor(tmp_path / 'rec' / 'bag.mcap') == []
    assert open_bag(tmp_path / 'rec').custom_data['hsv.run'] == 'scenario: test\n'
    assert (tmp_path / 'rec' / 'bag.mcap').exists() and path.exists()    # original kept


def test_a_full_disk_closes_the_bag_with_its_complete_chunks(tmp_path, monkeypatch):
    bag = RunBagWriter(tmp_path / 'bag', {}, TOPICS)
    real_write = mcap.McapWriter._write
    calls = {'n': 0}

    def failing_write(self, data):
        calls['n'] += 1
        if calls["n"] == 5:                 # the 5th chunk's write: part of it lands, then
            self._file.write(data[:len(data) // 3])      # ENOSPC (unbuffered: it is on disk)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(self, data)

    monkeypatch.setattr(mcap.McapWriter, '_write', failing_write)
    with pytest.raises(OSError):
        for k in range(SAMPLES):
            bag.write_sample(k * PERIOD_NS, _sample(k))
    monkeypatch.setattr(mcap.McapWriter, '_write', real_write)
    bag.close()                              # after the error: nothing more to do
    got = list(verify(tmp_path / 'bag').iter_raw())
    assert len(got) == 4 * 3 * CHUNK_PERIOD_NS // PERIOD_NS          # four complete chunks
    assert not (tmp_path / 'bag' / '.reserve').exists()
    assert doctor(tmp_path / 'bag' / 'bag.mcap') == []


def test_the_record_scanner_kernel_equals_its_py_func_and_the_reader(bag):
    """mcap.scan_messages (compiled) = its .py_func on a chunk, a cut one and a corrupt one; and
    the fast array path returns what the record-by-record reader returns."""
    from hsv_bag.rosbag2 import open_bag
    b = open_bag(bag)
    reader = b.reader
    ci = reader.contents.chunks[0]
    with open(reader.path, 'rb') as f:
        records = reader.chunk_records(ci, f)
    known = mcap.KNOWN_OPCODES
    for data in (records, records[:len(records) // 2], records[:40] + b'\xff' + records[41:]):
        buf = np.frombuffer(data, dtype=np.uint8)
        got = mcap.scan_messages(buf, known)
        want = mcap.scan_messages.py_func(buf, known)
        assert all(np.array_equal(a, b) for a, b in zip(got[:4], want[:4])) and got[4] == want[4]
    arrays = b.topic_arrays()
    slow: dict[str, list] = {}
    for topic, t_ns, raw in b.iter_raw():
        slow.setdefault(topic, []).append((t_ns, raw))
    for topic, (logs, blocks) in arrays.items():
        flat = [bytes(m) for blk in blocks for m in blk]
        assert list(zip(logs.tolist(), flat)) == slow[topic]
