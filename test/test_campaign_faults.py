"""``hsv-campaign`` as a process under the faults a user meets: Ctrl-C in the middle of the runs
(one line, exit 130, no traceback; the command it prints continues the campaign to the table
of an uninterrupted one, byte for byte) and a ``--scheduler`` where no Dask scheduler listens
(one line that says what to check, exit 2, no directory left, so the same command says the
same again)."""
import shlex
import signal
import socket
import subprocess
import sys
import time

CAMPAIGN = [sys.executable, '-m', 'hsv_studies.campaign']
PLAN = ['--runs', '100', '--chunk-runs', '10', '--set', 'duration_s=150.0']
QUIET = ['--quiet', '--no-figures']
WAIT_S = 300.0               # bound of every wait (a hang fails the test; no speed is asserted)


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)    # a background job inherits it ignored


def _campaign(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CAMPAIGN, *args], capture_output=True, text=True, timeout=WAIT_S)


def _as_module(command: str) -> list[str]:
    """The printed ``scripts/campaign.sh ...`` as the same module on this interpreter."""
    words = shlex.split(command)
    assert words[0] == 'scripts/campaign.sh', command
    return [*CAMPAIGN, *words[1:]]


def test_ctrl_c_mid_campaign_then_the_printed_command_gives_the_same_table(tmp_path):
    reference = _campaign(*PLAN, *QUIET, '--out', str(tmp_path / 'ref'))
    assert reference.returncode == 0, reference.stderr
    out = tmp_path / 'c'
    proc = subprocess.Popen([*CAMPAIGN, *PLAN, *QUIET, '--out', str(out)],
                            stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default)
    deadline = time.monotonic() + WAIT_S
    while len(list((out / 'chunks').glob('runs-*.npz'))) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)                  # mostly inside the compiled batch
    _, err = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and 'Error' not in err, err
    (line,) = err.strip().splitlines()
    assert line.startswith('hsv-campaign: interrupted: ') and ' of 100 runs kept in ' in line
    command = line.split('; continue with: ')[1]
    assert command == f'scripts/campaign.sh --resume --out {out} --no-figures'
    assert not (out / 'runs.csv').exists()
    resumed = subprocess.run([*_as_module(command), '--quiet'], capture_output=True, text=True,
                             timeout=WAIT_S)
    assert resumed.returncode == 0, resumed.stderr
    assert (out / 'runs.csv').read_bytes() == (tmp_path / 'ref' / 'runs.csv').read_bytes()


def test_no_scheduler_at_the_address_is_one_line_and_leaves_nothing(tmp_path):
    with socket.socket() as sock:            # bound, never listening: connections are refused
        sock.bind(('127.0.0.1', 0))
        address = f'tcp://127.0.0.1:{sock.getsockname()[1]}'
        out = tmp_path / 'c'
        for _ in range(2):                   # the same command again: the same answer
            proc = _campaign('--runs', '3', '--scheduler', address, '--out', str(out), *QUIET)
            assert proc.returncode == 2, proc.stderr
            (line,) = proc.stderr.strip().splitlines()
            assert line.startswith(f'hsv-campaign: error: --scheduler {address}: no Dask '
                                   'scheduler answered within '), line
            assert 'check the address and that a scheduler is running there' in line
            assert not out.exists() and list(tmp_path.iterdir()) == []
