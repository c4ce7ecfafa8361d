"""hsv-inspect: bag info (with its integrity check), the run's scenario, --echo and --csv, and
one-line errors (exit 2, nothing printed) for every way a bag is found broken."""
from __future__ import annotations

import csv
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import ADRC_INTERNALS, SAMPLES

from hsv_bag.inspect import format_time_point, main
from hsv_bag.messages import format_ns
from hsv_bag.rosbag2 import open_bag
from hsv_bag.runbag import load_run
from hsv_msgs_py import topics as T
from hsv_msgs_py.codecs import decode_joint_state
from hsv_msgs_py.status import EXIT_CONFIG
from hsv_testing.bags import BROKEN_KINDS, broken_copy

N_TOPICS = len(T.RECORDED)
REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope='module')
def run(bag):
    return load_run(bag)


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _ros2_bag_info_head(storage: str, files: list[str], n_topics: int, distro: str
                        ) -> list[str]:
    """The lines Jazzy's ``ros2 bag info`` prints for a synthetic run (format_bag_metadata.cpp):
    after an empty line, Files .. Topic information, then Service and Service information."""
    end = format_time_point((SAMPLES - 1) * 10_000_000)
    return ['', f'Files:             {files[0]}', 'Bag size:', f'Storage id:        {storage}',
            f'ROS Distro:        {distro}', 'Duration:          2.000000000s',
            f'Start:             {format_time_point(0)}', f'End:               {end}',
            f'Messages:          {n_topics * SAMPLES}', 'Topic information: Topic: ']


def _check_info(out: str, storage: str, files: list[str], distro: str = 'jazzy') -> None:
    lines = out.splitlines()
    head = _ros2_bag_info_head(storage, files, N_TOPICS, distro)
    for got, want in zip(lines, head):
        assert got.startswith(want), (got, want)
    assert lines[1 + N_TOPICS + 8:1 + N_TOPICS + 10] == ['Service:           0',
                                                         'Service information: ']
    topic_lines = lines[9:9 + N_TOPICS]
    assert all(x.startswith('Topic information: Topic: ' if i == 0 else ' ' * 19 + 'Topic: ')
               for i, x in enumerate(topic_lines))
    for t in T.RECORDED:
        assert (f'Topic: {T.fully_qualified(t.name)} | Type: {t.type_name} | Count: {SAMPLES} | '
                'Serialization Format: cdr') in [x[19:] for x in topic_lines]
    for text in ('Run (custom_data hsv.run):', '  controller: adrc', '  source: offline',
                 'Scenario (custom_data hsv.scenario):', '  name: nominal', '  duration_s: 2.0',
                 f'Storage:           {storage}, '):
        assert text in out, text
    qos = next(i for i, x in enumerate(lines) if x.startswith('QoS:'))
    assert all('reliable/keep_all/volatile' in x for x in lines[qos:qos + N_TOPICS])


def test_info_is_what_ros2_bag_info_shows_plus_the_run(bag, run_dir, capsys):
    (mcap,) = bag.glob('*.mcap')
    code, out, err = _run([run_dir], capsys)     # a run directory works too
    assert code == 0 and err == ''
    _check_info(out, 'mcap', [mcap.name])
    assert 'Storage:           mcap, 3 chunks, compression zstd' in out
    assert 'Integrity:         every CRC' in out


@pytest.fixture(scope='module')
def db3_bag(bag, tmp_path_factory):
    """The synthetic run as a rosbag2 sqlite3 bag (rosbags' writer, version 9), with its
    custom data and QoS."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    out = tmp_path_factory.mktemp('db3') / 'bag'
    with AnyReader([bag]) as src, \
            Writer(out, version=9, storage_plugin=StoragePlugin.SQLITE3) as dst:
        for k, v in open_bag(bag).custom_data.items():
            dst.set_custom_data(k, v)
        conns = {c.id: dst.add_connection(c.topic, c.msgtype, typestore=src.typestore,
                                          offered_qos_profiles=c.ext.offered_qos_profiles)
                 for c in src.connections}
        for c, t_ns, raw in src.messages():
            dst.write(conns[c.id], t_ns, raw)
    return out


def test_info_of_a_sqlite3_bag_is_the_same_ros2_bag_info(db3_bag, capsys):
    code, out, err = _run([db3_bag], capsys)
    assert code == 0 and err == '', err
    (db3,) = db3_bag.glob('*.db3')
    _check_info(out, 'sqlite3', [db3.name], 'rosbags')      # the distro its writer names
    assert 'Integrity:         sqlite3 integrity_check' in out


def test_echo_and_csv_read_a_sqlite3_bag_as_its_mcap_original(bag, db3_bag, capsys):
    for argv in (['--echo', 'hsv/measured', '--limit', '3'], ['--csv', 'hsv/eso/estimate']):
        code_a, out_a, _ = _run([bag, *argv], capsys)
        code_b, out_b, err_b = _run([db3_bag, *argv], capsys)
        assert code_a == code_b == 0 and out_a == out_b and out_a, err_b


def test_a_sqlite3_bag_whose_counts_disagree_is_one_line(db3_bag, tmp_path, capsys):
    import shutil
    import sqlite3

    copy = tmp_path / 'bag'
    shutil.copytree(db3_bag, copy)
    (db3,) = copy.glob('*.db3')
    with sqlite3.connect(db3) as db:
        db.execute('DELETE FROM messages WHERE id = (SELECT MAX(id) FROM messages)')
    code, out, err = _run([copy], capsys)
    assert code == EXIT_CONFIG and out == '' and len(err.strip().splitlines()) == 1
    assert 'metadata.yaml says' in err and 'the storage holds' in err


def test_echo_prints_yaml_documents_with_stamps(bag, capsys):
    code, out, _err = _run([bag, '--echo', 'hsv/measured', '--limit', '2'], capsys)
    assert code == 0
    docs = list(yaml.safe_load_all(out))
    assert len(docs) == 2
    assert '--- # /hsv/measured #1  stamp 0.010000000 s' in out
    recorded = [decode_joint_state(raw) for _t, _n, raw in
                 open_bag(bag).iter_raw(['/hsv/measured'])][:2]
    for doc, (t_ns, names, pos, vel, _eff) in zip(docs, recorded):
        assert doc['header']['stamp'] == {'sec': t_ns // T.NS_PER_S,
                                          'nanosec': t_ns % T.NS_PER_S}
        assert doc['name'] == names == ['pitch', 'elevator']
        # repr floats: the printed values read back exactly
        assert doc['position'] == list(pos)
        assert doc['velocity'] == list(vel)
    assert '#   pitch     position ' in out


def test_echo_of_an_unknown_topic_lists_the_topics(bag, capsys):
    code, out, err = _run([bag, '--echo', 'hsv/nope'], capsys)
    assert code == EXIT_CONFIG and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "topic 'hsv/nope' is not in" in lines[0]
    assert all(T.fully_qualified(t.name) in lines[0] for t in T.RECORDED)


def _read_csv(path):
    rows = list(csv.reader(io.StringIO(path.read_text())))
    return rows[0], rows[1:]


@pytest.mark.parametrize('topic,columns', [
    ('hsv/measured', ['pitch.position', 'pitch.velocity', 'elevator.position',
                      'elevator.velocity']),
    ('hsv/fin_cmd', ['elevator.position']),
    ('hsv/reference', ['phi_r_rad', 'phi_r_dot_radps', 'phi_r_ddot_radps2']),
    ('hsv/true_state', list(T.TRUE_STATE_FIELDS)),
    ('hsv/eso/estimate', list(T.ESTIMATE_FIELDS)),
    ('hsv/controller/internals', list(ADRC_INTERNALS)),
    ('/clock', []),
])
def test_csv_columns(bag, tmp_path, capsys, topic, columns):
    out = tmp_path / 'x.csv'
    code, _out, err = _run([bag, '--csv', topic, '--out', out], capsys)
    assert code == 0 and f'wrote {SAMPLES} rows' in err
    header, rows = _read_csv(out)
    assert header == ['time_s', *columns]
    assert len(rows) == SAMPLES
    assert [r[0] for r in rows[:2]] == ['0.000000000', '0.010000000']
    assert rows[-1][0] == format_ns(2 * T.NS_PER_S)


def test_csv_values_equal_the_bag(bag, run, tmp_path, capsys):
    """Values are written with repr: reading them back gives the bag's float64 exactly."""
    for topic, expected in (
            ('hsv/measured', {'pitch.position': run.measured['pitch_rad'],
                              'pitch.velocity': run.measured['pitch_rate_radps'],
                              'elevator.position': run.measured['fin_applied_rad']}),
            ('hsv/reference', run.reference),
            ('hsv/true_state', run.true_state),
            ('hsv/eso/estimate', run.estimate)):
        out = tmp_path / 'v.csv'
        assert _run([bag, '--csv', topic, '--out', out], capsys)[0] == 0
        header, rows = _read_csv(out)
        table = np.array([[float(v) for v in r] for r in rows])
        np.testing.assert_array_equal(table[:, 0], run.t_s)
        for name, values in expected.items():
            np.testing.assert_array_equal(table[:, header.index(name)], values, err_msg=name)


def test_csv_to_stdout_and_via_the_mcap_path(bag, capsys):
    (mcap,) = bag.glob('*.mcap')
    code, out, _err = _run([mcap, '--csv', '/hsv/measured'], capsys)   # leading '/' optional
    assert code == 0 and out.splitlines()[0].startswith('time_s,pitch.position')
    assert len(out.splitlines()) == SAMPLES + 1


def _broken(kind, bag, tmp_path):
    return broken_copy(kind, bag, tmp_path / kind)


@pytest.mark.parametrize('kind', sorted(BROKEN_KINDS))
@pytest.mark.parametrize('mode', [[], ['--echo', 'hsv/true_state'],
                                  ['--csv', 'hsv/true_state', '--out', 'f.csv']])
def test_broken_bag_is_one_line_error_exit_2(plain_bag, tmp_path, capsys, kind, mode):
    path, needle = broken_copy(kind, plain_bag, tmp_path / kind)
    mode = [str(tmp_path / m) if m == 'f.csv' else m for m in mode]
    code, out, err = _run([path, *mode], capsys)
    lines = err.strip().splitlines()
    assert code == EXIT_CONFIG and out == ''
    assert len(lines) == 1 and lines[0].startswith('hsv-inspect: error: ') and needle in lines[0]
    assert not (tmp_path / 'f.csv').exists()        # a partial read writes nothing


def test_inspect_script_names_the_corrupt_chunk(plain_bag, tmp_path):
    """scripts/inspect.sh on a bag with one byte changed inside its middle chunk (2 of 3, the
    messages of t = 1 .. 1.99 s): exit 2 and one error line naming the file and the chunk."""
    if Path(sys.prefix).resolve() != (REPO / '.venv').resolve():     # it would build that venv
        pytest.skip('scripts/inspect.sh runs the repository\'s .venv: run the tests with it '
                    '(scripts/test.sh)')
    path, needle = broken_copy('chunk_byte', plain_bag, tmp_path / 'chunk_byte')
    assert needle == 'chunk 2 of 3 (log time 1-1.99 s'
    proc = subprocess.run(['bash', str(REPO / 'scripts' / 'inspect.sh'), str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == EXIT_CONFIG and proc.stdout == ''
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'hsv-inspect: error: {path / "bag.mcap"}: {needle}'), lines[0]


def test_broken_bag_in_a_process_has_no_traceback(bag, tmp_path):
    path, _ = _broken('truncated', bag, tmp_path)
    proc = subprocess.run([sys.executable, '-m', 'hsv_bag.inspect', str(path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == EXIT_CONFIG
    assert 'Traceback' not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
