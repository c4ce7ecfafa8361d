"""hsv-run and hsv-simulate under faults a user meets: a full disk, a read-only or non-empty
--out, a bad reference CSV, a recorder killed by SIGKILL, Ctrl-C during start-up. Each gives one
clear error line, a non-zero exit, no traceback anywhere, and no lost data: the bag is readable,
or the tools say how to rebuild it."""
import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hsv_bag.rosbag2 import open_bag
from hsv_bag.runbag import load_run
from hsv_msgs_py import topics as T

pytestmark = pytest.mark.ros
RUN = [sys.executable, '-m', 'hsv_bringup.run']
SIMULATE = [sys.executable, '-m', 'hsv_bringup.offline']


@contextlib.contextmanager
def tmpfs(path: Path, size: str, read_only: bool = False):
    """A small tmpfs at ``path`` (skips where mounting is not permitted)."""
    path.mkdir(parents=True, exist_ok=True)
    opts = f'size={size}' + (',ro' if read_only else '')
    proc = subprocess.run(['mount', '-t', 'tmpfs', '-o', opts, 'tmpfs', str(path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {proc.stderr.strip()}')
    try:
        yield path
    finally:
        subprocess.run(['umount', '-l', str(path)], capture_output=True)


def _no_traceback(*texts: str) -> None:
    for text in texts:
        assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, text[-3000:]


def _logs(run_dir: Path) -> str:
    return ''.join(p.read_text() for p in sorted((run_dir / 'logs').glob('*.log')))


def _errors(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if ': error: ' in line]


def test_a_full_disk_is_one_error_and_a_readable_bag(ros_launch, tmp_path):
    with tmpfs(tmp_path / 'small', '300k') as small:
        run = ros_launch.start('run', [*RUN, '--out', str(small / 'run'), '--duration', '60',
                                       '--domain-id', str(ros_launch.domain_id)])
        line = ros_launch.wait_for_output(run, r'bag closed \(readable, up to t = ([\d.]+) s',
                                          120.0)
        ros_launch.shutdown()
        assert ros_launch.exit_codes['run'] == 1
        err = run.output('stderr')
        _no_traceback(err, _logs(small / 'run'))
        (only,) = _errors(err)
        assert only.startswith('hsv-run: error: recorder node exited with code 1: writing the '
                               'bag') and 'No space left on device' in only
        data = load_run(small / 'run' / 'bag')
        assert data.t_s[-1] == pytest.approx(float(line.group(1)), abs=0.006)
        assert data.counts[T.MEASURED.name] > 100


@pytest.mark.parametrize('tool', [RUN, SIMULATE], ids=['hsv-run', 'hsv-simulate'])
def test_a_read_only_out_is_one_line(tmp_path, tool):
    with tmpfs(tmp_path / 'ro', '64k', read_only=True) as ro:
        proc = subprocess.run([*tool, '--out', str(ro / 'run'), '--duration', '1'],
                              capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    prog = 'hsv-run' if tool is RUN else 'hsv-simulate'
    assert proc.stderr.strip().splitlines() == [
        f'{prog}: error: cannot create --out {ro / "run"}: Read-only file system']


@pytest.mark.parametrize('tool', [RUN, SIMULATE], ids=['hsv-run', 'hsv-simulate'])
def test_a_non_empty_out_is_refused_and_nothing_is_overwritten(tmp_path, tool):
    out = tmp_path / 'mine'
    out.mkdir()
    (out / 'scenario.yaml').write_text('my notes\n')
    proc = subprocess.run([*tool, '--out', str(out), '--duration', '1'], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert line.endswith(f'error: --out {out} exists and is not empty: give a new directory '
                         '(nothing is overwritten)')
    assert (out / 'scenario.yaml').read_text() == 'my notes\n'
    assert sorted(p.name for p in out.iterdir()) == ['scenario.yaml']


@pytest.mark.parametrize('content,expected', [
    ('time_s,pitch_deg\n0,3.3\n1,nan\n2,3.5\n', 'is not a finite number'),
    ('time_s,pitch_deg\n0,3.3\n2,3.4\n1,3.5\n', 'time must increase strictly'),
    (None, 'cannot open (No such file or directory)'),
])
@pytest.mark.parametrize('tool', [RUN, SIMULATE], ids=['hsv-run', 'hsv-simulate'])
def test_a_bad_reference_csv_is_one_line_before_any_file_is_written(tmp_path, tool, content,
                                                                     expected):
    csv = tmp_path / 'ref.csv'
    if content is not None:
        csv.write_text(content)
    out = tmp_path / 'run'
    proc = subprocess.run([*tool, '--out', str(out), '--set', 'reference.profile=csv', '--set',
                           f'reference.csv_file={csv}'], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert ': error: ' in line and expected in line and str(csv) in line
    assert not out.exists()


def test_a_killed_recorder_is_named_and_its_bag_can_be_rebuilt(ros_launch, tmp_path):
    run_dir = tmp_path / 'run'
    run = ros_launch.start('run', [*RUN, '--out', str(run_dir), '--domain-id',
                                   str(ros_launch.domain_id)])
    ros_launch.wait_for_output(run, r't = +([3-9]|\d\d+)\.\d+ / 150 s', 120.0)
    pid = _pid_of('hsv-recorder', run.pid)
    os.kill(pid, signal.SIGKILL)
    hint = ros_launch.wait_for_output(run, r'rebuild it with: scripts/recover.sh (\S+)$', 60.0)
    ros_launch.shutdown()
    err = run.output('stderr')
    _no_traceback(err)
    assert ros_launch.exit_codes['run'] == 1
    assert 'hsv-run: error: recorder node killed by SIGKILL' in err
    assert re.search(r'the bag \S+ is not readable \(.*\); \d+ complete chunks up to t = [\d.]+ s '
                     r'are on disk', err)
    proc = subprocess.run([sys.executable, '-m', 'hsv_bag.recover', hint.group(1)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f'hsv-bag-recover: {run_dir / "bag-recovered"}: ')
    data = load_run(run_dir / 'bag-recovered')       # the original is left as it was
    assert data.counts[T.MEASURED.name] >= 300       # at least the 3 s of completed chunks


def _pid_of(comm: str, parent: int) -> int:
    for d in Path('/proc').glob('[0-9]*'):
        try:
            if (d / 'comm').read_text().strip() == comm[:15] and int(
                    (d / 'stat').read_text().split(') ')[1].split()[1]) == parent:
                return int(d.name)
        except (OSError, ValueError, IndexError):
            continue
    raise AssertionError(f'no process {comm} under {parent}')


@pytest.mark.parametrize('delay_s', [0.0, 0.05, 0.15, 0.3, 0.5])
def test_ctrl_c_during_start_up_leaves_a_readable_bag_and_no_traceback(ros_launch, tmp_path,
                                                                       delay_s):
    run_dir = tmp_path / 'run'
    run = ros_launch.start('run', [*RUN, '--out', str(run_dir), '--domain-id',
                                   str(ros_launch.domain_id)])
    deadline = time.monotonic() + 120
    while not (run_dir / 'bag' / 'bag.mcap').exists() and time.monotonic() < deadline:
        time.sleep(0.005)
    time.sleep(delay_s)
    os.killpg(run.pid, signal.SIGINT)                # Ctrl-C reaches the whole process group
    ros_launch.wait_for_output(run, r'bag closed \(readable|no bag was written', 60.0)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['run'] == 130
    _no_traceback(run.output(), _logs(run_dir))
    if (run_dir / 'bag').exists():
        open_bag(run_dir / 'bag')                    # opens (possibly empty)


def test_a_run_leaving_the_fit_box_warns_on_the_console_and_in_its_record(ros_launch, tmp_path):
    """--set plant.disturbance_amplitude_nm=3e7 drives alpha past 8 deg within 2 s: hsv-run
    says so on the console (as hsv-simulate does), and metrics.json, the bag's run description
    and the results table mark the run as outside the model's validity."""
    import json

    import yaml
    run_dir = tmp_path / 'run'
    run = ros_launch.start('run', [*RUN, '--out', str(run_dir), '--duration', '5', '--set',
                                   'plant.disturbance_amplitude_nm=3e7', '--domain-id',
                                   str(ros_launch.domain_id)])
    ros_launch.wait_for_output(run, r'\| nominal/backstepping/node graph † \|', 120.0)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['run'] == 0
    err = run.output('stderr')
    assert re.search(r'hsv-run: warning: t = [\d.]+ s: left the winged-cone fit box: alpha', err)
    assert 'OUTSIDE the winged-cone fit box' in run.output('stdout')
    metrics = json.loads((run_dir / 'metrics.json').read_text())
    assert metrics['metrics']['outside_fit_box'][0].startswith('alpha from t = ')
    info = yaml.safe_load(load_run(run_dir / 'bag').custom_data['hsv.run'])
    assert info['outside_fit_box'][0].startswith('alpha from t = ')
