"""Run bags as rosbag2 writes them: MCAP records checked by independent readers (the `mcap`
library's, validating every CRC, and rosbags), log-time order and indexes as `mcap doctor`
checks them on the library's parser and by the official `mcap doctor` where one is installed,
metadata version 9 as Jazzy writes it, crash safety and recovery, and one-line errors for
every way a bag is found broken.
"""
from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from hsv_bag.mcap_format import McapError
from hsv_bag.mcap_reader import McapReader
from hsv_bag.mcap_scan import KNOWN_OPCODES, scan_messages
from hsv_bag.mcap_writer import McapWriter
from hsv_bag.recover import recover
from hsv_bag.rosbag2 import BagError, open_bag, verify
from hsv_bag.runbag import CHUNK_PERIOD_NS, RunBagWriter, load_run
from hsv_msgs_py import topics as T
from hsv_testing.bags import BROKEN_KINDS, broken_copy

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


CONFORMANCE_BAGS = ('zstd', 'plain', 'synthetic_run')     # per sample; uncompressed; write_run


def _conformance_bag(name: str, bags, bag) -> tuple[Path, list]:
    """A bag of ours and its messages as our reader returns them (topic, log time, data)."""
    path = bag if name == 'synthetic_run' else bags[name]
    return path / 'bag.mcap', list(open_bag(path).iter_raw())


@pytest.mark.parametrize('name', CONFORMANCE_BAGS)
def test_the_mcap_library_reads_every_message_as_ours_every_crc_checked(name, bags, bag):
    """The `mcap` library's reader (its own parser, chunk CRCs validated) through our summary
    and chunk indexes returns every message as ours does, in file order and in log-time
    order, and the summary describes what is in the file."""
    from mcap.reader import make_reader

    file, ours = _conformance_bag(name, bags, bag)
    if name != 'synthetic_run':
        assert ours == bags[name + '_msgs']
    with open(file, 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        in_file_order = [(ch.topic, m.log_time, m.publish_time, m.data) for _s, ch, m in
                         reader.iter_messages(log_time_order=False)]
        in_time_order = [(ch.topic, m.log_time, m.data) for _s, ch, m in
                         reader.iter_messages(log_time_order=True)]
        records = [(m.name, m.metadata) for m in reader.iter_metadata()]
        metadata = dict(records)                            # the last of a name, as rosbag2
    assert [(t, log, data) for t, log, _pub, data in in_file_order] == ours
    assert in_time_order == ours                        # file order is log-time order
    assert all(pub == log for _t, log, pub, _d in in_file_order)
    st = summary.statistics
    assert st.message_count == len(ours) and st.chunk_count == len(summary.chunk_indexes)
    assert (st.message_start_time, st.message_end_time) == (ours[0][1], ours[-1][1])
    by_topic = {c.topic: cid for cid, c in summary.channels.items()}
    assert dict(st.channel_message_counts) == {
        by_topic[t]: n for t, n in zip(*np.unique([t for t, _l, _d in ours], return_counts=True))}
    assert len(summary.chunk_indexes) == -(-(ours[-1][1] + 1) // CHUNK_PERIOD_NS)  # 1 s each
    assert st.channel_count == len(summary.channels) and st.schema_count == len(summary.schemas)
    # rosbag2's record when the file is opened, ours, rosbag2's when it is closed (Jazzy).
    assert [n for n, _m in records] == ['rosbag2', 'hsv', 'rosbag2']
    opened = yaml.safe_load(records[0][1]['serialized_metadata'])
    assert opened['message_count'] == 0 and opened['ros_distro'] == 'jazzy'
    assert st.metadata_count == len(records) == 3 and 'hsv.run' in metadata['hsv']
    assert rosbag2_record_info(file) == yaml.safe_load(
        (file.parent / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    for ch in summary.channels.values():
        assert ch.message_encoding == 'cdr'
        assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['reliability'] == \
            'reliable'
        assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == 'ros2msg' and schema.data    # the real ros2msg text


def rosbag2_record_info(file: Path) -> dict:
    """The BagMetadata of the file's last ``rosbag2`` Metadata record (the one Jazzy's MCAP
    storage plugin reads), read with the `mcap` library: keys as Jazzy writes them."""
    from mcap.reader import make_reader

    with open(file, 'rb') as f:
        found = [m.metadata for m in make_reader(f, validate_crcs=True).iter_metadata()
                 if m.name == 'rosbag2']
    assert found and all(list(m) == ['serialized_metadata'] for m in found)
    return yaml.safe_load(found[-1]['serialized_metadata'])


def library_doctor(path: Path) -> list[str]:
    """What `mcap doctor --strict-message-order` checks, with the `mcap` library's record
    parser (independent of ours) validating the data-section and every chunk CRC, and the
    record layout of the spec for offsets: log times non-decreasing in file order; each chunk's
    time bounds; every message index entry pointing at a message of its channel and log time,
    and every message indexed once; chunk indexes, statistics, summary offsets and the
    summary CRC matching the file."""
    import io
    import struct
    import zlib

    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, ChunkIndex, Footer, MessageIndex, Statistics, SummaryOffset
    from mcap.stream_reader import StreamReader, get_chunk_data_stream

    data = path.read_bytes()
    problems: list[str] = []
    chunks: list[tuple[Chunk, list[MessageIndex]]] = []
    chunk_indexes, offsets, stats, footer = [], [], None, None
    for rec in StreamReader(io.BytesIO(data), validate_crcs=True, emit_chunks=True).records:
        if isinstance(rec, Chunk):
            chunks.append((rec, []))
        elif isinstance(rec, MessageIndex):
            chunks[-1][1].append(rec)
        elif isinstance(rec, ChunkIndex):
            chunk_indexes.append(rec)
        elif isinstance(rec, Statistics):
            stats = rec
        elif isinstance(rec, SummaryOffset):
            offsets.append(rec)
        elif isinstance(rec, Footer):
            footer = rec
    last, counts, n_messages = -1, {}, 0
    for chunk, indexes in chunks:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        raw, pos, messages = stream.read(size), 0, {}
        while pos < len(raw):
            op, length = struct.unpack_from('<BQ', raw, pos)
            if op == 0x05:
                messages[pos] = struct.unpack_from('<HIQ', raw, pos + 9)   # channel, seq, log
            pos += 9 + length
        times = [log for _c, _s, log in messages.values()]
        if times and (min(times), max(times)) != (chunk.message_start_time,
                                                  chunk.message_end_time):
            problems.append(f'chunk time bounds {chunk.message_start_time}.. do not match')
        for cid, _seq, log in messages.values():
            if log < last:
                problems.append(f'log_time {log} is less than the latest {last}')
            last = max(last, log)
            counts[cid] = counts.get(cid, 0) + 1
        indexed = [(log, off, idx.channel_id) for idx in indexes for log, off in idx.records]
        if sorted(off for _l, off, _c in indexed) != sorted(messages):
            problems.append(f'chunk at {chunk.message_start_time}: messages indexed != messages')
        for log, off, cid in indexed:
            if messages.get(off, (None, None, None))[::2] != (cid, log):
                problems.append(f'message index entry ({log}, {off}) is wrong')
        n_messages += len(messages)
    if len(chunk_indexes) != len(chunks):
        problems.append('chunk indexes do not match the chunks')
    for ci, (chunk, indexes) in zip(chunk_indexes, chunks):
        at = ci.chunk_start_offset
        op, length = struct.unpack_from('<BQ', data, at)
        found = Chunk.read(ReadDataStream(io.BytesIO(data[at + 9:at + 9 + length])))
        if op != 0x06 or ci.chunk_length != 9 + length or found != chunk \
                or (ci.message_start_time, ci.message_end_time, ci.compression,
                    ci.compressed_size, ci.uncompressed_size) != (
                    chunk.message_start_time, chunk.message_end_time, chunk.compression,
                    len(chunk.data), chunk.uncompressed_size):
            problems.append(f'chunk index at {at} does not describe its chunk')
        index_bytes = 0
        for cid, off in ci.message_index_offsets.items():
            op, length = struct.unpack_from('<BQ', data, off)
            index_bytes += 9 + length
            if op != 0x07 or struct.unpack_from('<H', data, off + 9)[0] != cid:
                problems.append(f'chunk index at {at}: message index offset {off} is wrong')
        if index_bytes != ci.message_index_length or len(indexes) != len(
                ci.message_index_offsets):
            problems.append(f'chunk index at {at}: message index length is wrong')
    if stats is None or dict(stats.channel_message_counts) != counts \
            or stats.message_count != n_messages or stats.chunk_count != len(chunks):
        problems.append('statistics do not match the messages')
    if footer is None or footer.summary_crc != zlib.crc32(data[footer.summary_start:-8 - 4]):
        problems.append('the summary CRC does not match')
    for so in offsets:
        pos, end = so.group_start, so.group_start + so.group_length
        while pos < end:
            op, length = struct.unpack_from('<BQ', data, pos)
            if op != so.group_opcode:
                problems.append(f'summary offset of group {so.group_opcode:#x} is wrong')
                break
            pos += 9 + length
    return problems


@pytest.mark.parametrize('name', CONFORMANCE_BAGS)
def test_the_library_doctor_is_clean_and_catches_a_changed_index(name, bags, bag, tmp_path):
    file, _ = _conformance_bag(name, bags, bag)
    assert library_doctor(file) == []
    # A message index entry moved to the next message: every CRC outside the data-section
    # one still checks out, only an index check sees it (the data CRC is zeroed to let the
    # library's reader through, as a writer without data CRCs would have it).
    data = bytearray(file.read_bytes())
    ci = McapReader(file).chunks_in_file_order[0]
    off = min(ci.message_index_offsets.values())
    data[off + 9 + 6 + 8] ^= 0x01                       # the first entry's offset, +-1
    summary_start = int.from_bytes(data[-8 - 20:-8 - 12], 'little')     # from the footer
    data[summary_start - 4:summary_start] = bytes(4)   # DataEnd's CRC field: 0 = not checked
    broken = tmp_path / 'index.mcap'
    broken.write_bytes(bytes(data))
    assert any('message index entry' in p or 'messages indexed' in p
               for p in library_doctor(broken))


def _mcap_cli() -> str | None:
    """The official `mcap` CLI: HSV_MCAP_CLI, else `mcap` on PATH."""
    return os.environ.get('HSV_MCAP_CLI') or shutil.which('mcap')


@pytest.mark.skipif(_mcap_cli() is None,
                    reason='no official mcap CLI: put `mcap` (github.com/foxglove/mcap, '
                           'go/cli/mcap or rust/cli) on PATH or name it in HSV_MCAP_CLI')
@pytest.mark.parametrize('name', CONFORMANCE_BAGS + ('recovered',))
def test_the_official_mcap_doctor_is_clean(name, bags, bag, tmp_path):
    """`mcap doctor --strict-message-order` on our bags: exit 0 and no diagnostic; on the same
    bag with one byte changed in a chunk: an error (a CRC or zstd error, the statistics)."""
    import subprocess

    cli = _mcap_cli()
    if name == 'recovered':
        path, _ = broken_copy('unclosed', bags['zstd'], tmp_path / 'unclosed')
        file = recover(path, tmp_path / 'rec').path / 'bag.mcap'
    else:
        file, _ = _conformance_bag(name, bags, bag)
    flags = ['--strict-message-order'] if '--strict-message-order' in subprocess.run(
        [cli, 'doctor', '--help'], capture_output=True, text=True).stdout else []
    done = subprocess.run([cli, 'doctor', *flags, str(file)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == '' and done.stderr.strip() == '', \
        done.stdout + done.stderr
    path, _ = broken_copy('chunk_byte', file.parent, tmp_path / 'chunk_byte')
    done = subprocess.run([cli, 'doctor', *flags, str(path / 'bag.mcap')], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode != 0 and (done.stdout + done.stderr).strip()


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
    reader = McapReader(file)                           # reading without the data-section check
    for read in (reader.verify, lambda: list(reader.iter_messages()), reader.message_arrays):
        with pytest.raises(McapError) as err:
            read()
        assert str(err.value).startswith(file + ': ' + needle), str(err.value)


def test_a_changed_byte_outside_the_chunks_is_said_to_be_there(bags, tmp_path):
    """A byte changed in a message index (between two chunks): every chunk checks out, so the
    data section's CRC error says the change is outside the chunks."""
    path = tmp_path / 'index'
    shutil.copytree(bags['plain'], path)
    file = path / 'bag.mcap'
    ci = McapReader(file).chunks_in_file_order[12]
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
    assert library_doctor(tmp_path / 'rec' / 'bag.mcap') == []
    assert open_bag(tmp_path / 'rec').custom_data['hsv.run'] == 'scenario: test\n'
    info = rosbag2_record_info(tmp_path / 'rec' / 'bag.mcap')      # rebuilt, not the old one
    assert info == yaml.safe_load((tmp_path / 'rec' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information'] and info['message_count'] == r.messages
    assert (tmp_path / 'rec' / 'bag.mcap').exists() and path.exists()    # original kept


def test_a_full_disk_closes_the_bag_with_its_complete_chunks(tmp_path, monkeypatch):
    bag = RunBagWriter(tmp_path / 'bag', {}, TOPICS)
    real_write = McapWriter._write
    calls = {'n': 0}

    def failing_write(self, data):
        calls['n'] += 1
        if calls["n"] == 5:                 # the 5th chunk's write: part of it lands, then
            self._file.write(data[:len(data) // 3])      # ENOSPC (unbuffered: it is on disk)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(self, data)

    monkeypatch.setattr(McapWriter, '_write', failing_write)
    with pytest.raises(OSError):
        for k in range(SAMPLES):
            bag.write_sample(k * PERIOD_NS, _sample(k))
    monkeypatch.setattr(McapWriter, '_write', real_write)
    bag.close()                              # after the error: nothing more to do
    got = list(verify(tmp_path / 'bag').iter_raw())
    assert len(got) == 4 * 3 * CHUNK_PERIOD_NS // PERIOD_NS          # four complete chunks
    assert not (tmp_path / 'bag' / '.reserve').exists()
    assert library_doctor(tmp_path / 'bag' / 'bag.mcap') == []
    assert rosbag2_record_info(tmp_path / 'bag' / 'bag.mcap')['message_count'] == len(got)


def test_the_record_scanner_kernel_equals_its_py_func_and_the_reader(bag):
    """scan_messages (compiled) = its .py_func on a chunk, a cut one and a corrupt one; and
    the fast array path returns what the record-by-record reader returns."""
    from hsv_bag.rosbag2 import open_bag
    b = open_bag(bag)
    reader = b.reader
    ci = reader.contents.chunks[0]
    with open(reader.path, 'rb') as f:
        records = reader.chunk_records(ci, f)
    known = KNOWN_OPCODES
    for data in (records, records[:len(records) // 2], records[:40] + b'\xff' + records[41:]):
        buf = np.frombuffer(data, dtype=np.uint8)
        got = scan_messages(buf, known)
        want = scan_messages.py_func(buf, known)
        assert all(np.array_equal(a, b) for a, b in zip(got[:4], want[:4])) and got[4] == want[4]
    arrays = b.topic_arrays()
    slow: dict[str, list] = {}
    for topic, t_ns, raw in b.iter_raw():
        slow.setdefault(topic, []).append((t_ns, raw))
    for topic, (logs, blocks) in arrays.items():
        flat = [bytes(m) for blk in blocks for m in blk]
        assert list(zip(logs.tolist(), flat)) == slow[topic]
