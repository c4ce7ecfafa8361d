"""Every command of the product says a bad command line in one line: a bad option value, an
unknown option or a missing argument is ``<prog>: error: ...`` (the value, what is allowed, where
the options are listed) on one stderr line, exit code 2 (EXIT_CONFIG), and nothing is written;
``--help`` still prints the whole help. The commands are the ``hsv-*`` console scripts of
every package (the ``scripts/*.sh`` wrappers run the same modules) and scripts/bench.py."""
import re
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import pytest

from hsv_bringup import rosenv
from hsv_msgs_py.status import EXIT_CONFIG

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
BENCH = [sys.executable, str(REPO / 'scripts' / 'bench.py')]

# command -> (its module, the arguments it needs, a bad option value or a missing argument,
# what the error line says of it)
COMMANDS = {
    'hsv-run': ('hsv_bringup.run', [], ['--duration', 'abc'], "'abc' (allowed a number"),
    'hsv-simulate': ('hsv_bringup.offline', [], ['--duration', 'abc'],
                     "'abc' (allowed a number"),
    'hsv-campaign': ('hsv_studies.campaign', [], ['--runs', 'abc'],
                     "'abc' (allowed a whole number"),
    'hsv-compare': ('hsv_studies.compare', ['runs/x'], [], 'arguments are required: BAG'),
    'hsv-reproduce': ('hsv_studies.reproduce', [], ['--campaign-runs', '1.5'],
                      "'1.5' (allowed a whole number"),
    'hsv-inspect': ('hsv_bag.inspect', ['runs/x'], ['runs/x', '--limit', 'ten'],
                    "'ten' (allowed a whole number"),
    'hsv-replay': ('hsv_bringup.replay', ['runs/x'], ['runs/x', '--rate', 'fast'],
                   "'fast' (allowed a number"),
    'hsv-bag-recover': ('hsv_bag.recover', ['runs/x'], [], 'arguments are required: BAG'),
    'hsv-trim': ('hsv_design.cli', [], ['--earth', 'round'],
                 "'round' (choose from 'flat', 'spherical')"),
    'hsv-tune-adrc': ('hsv_design.tuning', ['--out', 'g.yaml'],
                      ['--out', 'g.yaml', '--seed', 'x'], "'x' (allowed a whole number"),
    'hsv-tune': ('hsv_studies.tune', ['--law', 'adrc', '--params', 'kp_ps2', '--bounds', '1:2',
                                      '--out', 't.yaml'],
                 ['--law', 'adrc', '--params', 'kp_ps2', '--bounds', '1:2', '--out', 't.yaml',
                  '--draws', 'x'], "'x' (allowed a whole number"),
    'bench.py': (None, [], ['--repeat', 'abc'], "'abc' (allowed a whole number"),
}
PROG = {'hsv-reproduce': 'reproduce'}   # the name its progress lines use too
# A semantic usage error said through the parser (parser.error) is one line as well.
PARSER_ERRORS = [('hsv-inspect', ['runs/x', '--limit', '3'], '--limit N needs --echo'),
                 ('hsv-tune-adrc', ['--out', 'g.yaml', '--maxiter', '0'], 'must be >= 1'),
                 ('hsv-run', ['--compression', 'lz4'], "'lz4' (choose from 'zstd', 'none')"),
                 ('bench.py', ['--only', 'loop,graf'], "--only 'graf' is not a section: "
                  'allowed loop, writer, campaign, dask, graph')]


@pytest.fixture(scope='module')
def env():
    domain = rosenv.allocate_domain_id()       # no command gets as far as ROS; if one did,
    try:                                         # it would stay on loopback, on its own domain
        yield rosenv.ros_environment(domain)
    finally:
        rosenv.release_domain_id(domain)


def _command(name: str) -> list[str]:
    return BENCH if name == 'bench.py' else [str(BIN / name)]


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def _one_error_line(proc: subprocess.CompletedProcess, prog: str, cwd: Path) -> str:
    lines = proc.stderr.splitlines()
    assert proc.returncode == EXIT_CONFIG, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'{prog}: error: '), lines[0]
    assert 'usage:' not in proc.stderr and proc.stdout == ''
    assert list(cwd.iterdir()) == [], 'a bad command line wrote something'
    return lines[0]


def test_every_command_is_in_the_table():
    scripts = {e.name: e.value.split(':')[0] for e in entry_points(group='console_scripts')
               if e.value.startswith('hsv_')}
    commands = {n: m for n, m in scripts.items() if not n.endswith('_node')}   # ROS nodes take
    assert commands == {n: c[0] for n, c in COMMANDS.items() if c[0]}          # ROS arguments
    # Each scripts/*.sh command wrapper runs one of these modules.
    for sh in (REPO / 'scripts').glob('*.sh'):
        found = re.search(r'exec "\$HSV_VENV_PYTHON" -m (\S+)', sh.read_text())
        if found and found.group(1) != 'pytest':
            assert found.group(1) in commands.values(), sh.name


@pytest.mark.parametrize('name', COMMANDS)
def test_a_bad_value_and_an_unknown_option_are_one_line_and_exit_2(name, tmp_path, env):
    _, needs, bad, said = COMMANDS[name]
    prog = PROG.get(name, name)
    line = _one_error_line(_run([*_command(name), *bad], tmp_path, env), prog, tmp_path)
    assert said in line and line.endswith('see --help)'), line
    line = _one_error_line(_run([*_command(name), *needs, '--bogus-option'], tmp_path, env),
                           prog, tmp_path)
    assert line == f'{prog}: error: unrecognized arguments: --bogus-option (see --help)'


@pytest.mark.parametrize('name,args,said', PARSER_ERRORS)
def test_a_usage_error_of_the_command_itself_is_one_line(name, args, said, tmp_path, env):
    line = _one_error_line(_run([*_command(name), *args], tmp_path, env), name, tmp_path)
    assert said in line, line


@pytest.mark.parametrize('name', ['hsv-campaign', 'hsv-replay', 'hsv-trim'])
def test_help_is_still_the_whole_help(name, tmp_path, env):
    proc = _run([*_command(name), '--help'], tmp_path, env)
    assert proc.returncode == 0 and proc.stderr == ''
    assert proc.stdout.startswith(f'usage: {name}') and len(proc.stdout.splitlines()) > 10
    assert list(tmp_path.iterdir()) == []
