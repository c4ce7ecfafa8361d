"""Every command behaves in a pipe: when the reader of its stdout has gone (``hsv-trim ... |
head -1``), the command ends quietly, with no traceback and no "Exception ignored" line, and
exit code 141 (EXIT_PIPE = 128 + SIGPIPE, what the shell reports for ``cat`` or ``yes`` there).
The fix is in the entry point every command shares (hsv_msgs_py.status.console_entry).

Verified with real pipes: one whose read end is closed before the command starts (every write
fails, whatever the timing), and ``| head -1`` in bash on an output larger than a pipe's
buffer; for hsv-trim, hsv-inspect and hsv-compare, as console scripts and as ``python -m``
(what scripts/*.sh run).
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hsv_msgs_py.status import EXIT_PIPE

BIN = Path(sys.executable).parent


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp('pipes') / 'run'
    subprocess.run([str(BIN / 'hsv-simulate'), '--duration', '2', '--out', str(out), '--quiet'],
                   check=True, capture_output=True, timeout=300)
    return out


def commands(run_dir: Path) -> dict[str, list[str]]:
    return {'trim': ['hsv-trim', '--schedule'],
            'inspect': ['hsv-inspect', str(run_dir)],
            'echo': ['hsv-inspect', str(run_dir), '--echo', 'hsv/measured'],
            'compare': ['hsv-compare', str(run_dir), str(run_dir)]}


MODULES = {'hsv-trim': 'hsv_design.cli', 'hsv-inspect': 'hsv_bag.inspect',
           'hsv-compare': 'hsv_studies.compare'}


@pytest.mark.parametrize('form', ['console script', 'python -m'])
@pytest.mark.parametrize('name', ['trim', 'inspect', 'echo', 'compare'])
def test_a_reader_that_has_gone_ends_the_command_quietly(name, form, run_dir, tmp_path):
    argv = commands(run_dir)[name]
    cmd = [str(BIN / argv[0])] if form == 'console script' else \
        [sys.executable, '-m', MODULES[argv[0]]]
    read_end, write_end = os.pipe()
    os.close(read_end)                      # nobody will read: every write fails (EPIPE)
    try:
        proc = subprocess.run(cmd + argv[1:], stdout=write_end, stderr=subprocess.PIPE,
                              text=True, cwd=tmp_path, timeout=300)
    finally:
        os.close(write_end)
    assert proc.returncode == EXIT_PIPE, proc.stderr
    # No traceback, no "Exception ignored in ..."; compare still says what it wrote.
    assert proc.stderr == '' or proc.stderr.startswith('hsv-compare: wrote ') and \
        len(proc.stderr.splitlines()) == 1, proc.stderr


@pytest.mark.parametrize('name', ['trim', 'echo', 'compare'])
def test_head_takes_the_first_line_and_the_command_exits_141(name, run_dir, tmp_path):
    argv = commands(run_dir)[name]
    whole = subprocess.run([str(BIN / argv[0])] + argv[1:], capture_output=True, text=True,
                           cwd=tmp_path, timeout=300)
    assert whole.returncode == 0, whole.stderr
    # Output larger than a pipe's buffer (64 KiB) makes the command write after head is gone.
    repeat = 1 if len(whole.stdout) > 70_000 else 40
    script = (f'for i in $(seq {repeat}); do "$@" || exit $?; done | head -1; '
              'echo "status ${PIPESTATUS[0]}" >&2')
    proc = subprocess.run(['bash', '-c', script, 'pipe', str(BIN / argv[0])] + argv[1:],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.stdout == whole.stdout.splitlines(keepends=True)[0]
    errors = [line for line in proc.stderr.splitlines() if not line.startswith('hsv-compare: ')]
    assert errors == [f'status {EXIT_PIPE}'], proc.stderr
