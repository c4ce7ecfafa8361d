"""The colcon path (docs/colcon.md): build src/ in a workspace outside the repository, run from
its install/ tree, and run every package's own tests with ``colcon test``.

The workspace is a fresh temporary directory holding a copy of ``src/`` (a copy, not symlinks:
``colcon test`` runs each package's tests in its source directory, and numba writes its cache
next to the modules it compiles, so nothing here writes into the repository). colcon is the
venv's (requirements.lock), and so is the Python it builds and runs with; ROS 2 comes from the
venv too (no /opt/ros). The commands are exactly those of docs/colcon.md.

The venv also holds the repository's packages as editable installs (scripts/bootstrap.sh runs
``pip install -e``): a module missing from the workspace's PYTHONPATH would silently come from
the repository. A ``sitecustomize`` on PYTHONPATH removes those editable finders in every
process here, so each ``hsv_*`` module comes from the workspace or fails to import.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from hsv_bringup import rosenv

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = REPO / '.venv' / 'bin'
PACKAGES = sorted(p.name for p in (REPO / 'src').iterdir() if (p / 'package.xml').is_file())
PY = f'python{sys.version_info.major}.{sys.version_info.minor}'

HIDE_EDITABLE_INSTALLS = '''\
"""Test only: drop the venv's editable finders of the repository's packages (see test_colcon)."""
import sys

sys.meta_path[:] = [f for f in sys.meta_path
                    if not getattr(f, '__module__', '').startswith('__editable___hsv_')]
'''

RESULTS_HEADER = '| run | RMS e [deg] |'
SUMMARY = re.compile(r'Summary: (\d+) tests, (\d+) errors, (\d+) failures, (\d+) skipped')


def _environment(workspace: Path) -> dict[str, str]:
    """The caller's environment, without any other workspace, with the venv's tools first."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH',
                        'PYTHONPATH', 'VIRTUAL_ENV', 'COLCON_HOME', 'COLCON_DEFAULTS_FILE')}
    hide = workspace.parent / 'hide_editable'
    hide.mkdir(exist_ok=True)
    (hide / 'sitecustomize.py').write_text(HIDE_EDITABLE_INSTALLS)
    env['PYTHONPATH'] = str(hide)
    env['PATH'] = f'{VENV_BIN}{os.pathsep}{env.get("PATH", "")}'
    env['COLCON_HOME'] = str(workspace.parent / 'colcon_home')     # no user colcon defaults
    return env


def _run(argv: list[str], workspace: Path, env: dict[str, str], timeout: float,
         ) -> subprocess.CompletedProcess:
    proc = subprocess.run(argv, cwd=workspace, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False)
    assert proc.returncode == 0, (
        f'{" ".join(argv[-1:] if argv[0] == "bash" else argv)}: exit {proc.returncode}\n'
        f'--- stdout (end)\n{proc.stdout[-6000:]}\n--- stderr (end)\n{proc.stderr[-6000:]}')
    return proc


def _in_workspace(script: str) -> list[str]:
    """A bash command line run after sourcing the workspace's setup (as docs/colcon.md does)."""
    return ['bash', '-c', f'set -e\nsource install/setup.bash\n{script}']


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    root = tmp_path_factory.mktemp('colcon')
    assert not root.resolve().is_relative_to(REPO), f'{root} is inside the repository'
    ws = root / 'hsv_ws'
    shutil.copytree(REPO / 'src', ws / 'src', ignore=shutil.ignore_patterns(
        '__pycache__', '*.egg-info', 'build', 'install', 'log', '.pytest_cache'))
    env = _environment(ws)
    t0 = time.monotonic()
    _run(['colcon', 'build', '--base-paths', 'src'], ws, env, timeout=600)
    print(f'colcon build: {time.monotonic() - t0:.1f} s')
    return ws, env


def test_build_installs_every_package(workspace):
    ws, _env = workspace
    assert len(PACKAGES) == 10, PACKAGES
    for pkg in PACKAGES:
        prefix = ws / 'install' / pkg
        assert (prefix / 'share' / pkg / 'package.xml').is_file(), pkg
        assert (prefix / 'share/ament_index/resource_index/packages' / pkg).is_file(), pkg
        assert (prefix / 'lib' / PY / 'site-packages' / pkg / '__init__.py').is_file(), pkg
    # the Fast DDS profile is package data (and in share/), not a file of the repository
    assert (ws / 'install/hsv_bringup/lib' / PY / 'site-packages/hsv_bringup/config'
            / 'fastdds_localhost.xml').is_file()
    assert (ws / 'install/hsv_bringup/share/hsv_bringup/config/fastdds_localhost.xml').is_file()
    assert (ws / 'install/hsv_bringup/lib/hsv_bringup/hsv-run').is_file()


def test_modules_come_from_the_install_tree(workspace):
    ws, env = workspace
    probe = ('import importlib, sys\n'
             f'for name in {PACKAGES!r}:\n'
             '    print(name, importlib.import_module(name).__file__)\n'
             'from hsv_bringup.rosenv import fastdds_profile_path\n'
             'print("profile", fastdds_profile_path({}))\n')
    out = _run(_in_workspace(f"python - <<'EOF'\n{probe}EOF"), ws, env, timeout=120).stdout
    where = dict(line.split(' ', 1) for line in out.splitlines() if ' ' in line)
    for pkg in PACKAGES:
        expected = ws / 'install' / pkg / 'lib' / PY / 'site-packages' / pkg / '__init__.py'
        assert Path(where[pkg]) == expected, f'{pkg} imported from {where[pkg]}'
    profile = Path(where['profile'])
    assert profile.is_file() and profile.is_relative_to(ws / 'install'), profile


def test_hsv_run_from_the_install_tree(workspace):
    ws, env = workspace
    t0 = time.monotonic()
    proc = _run(_in_workspace('install/hsv_bringup/lib/hsv_bringup/hsv-run '
                              '--duration 1 --out run'), ws, env, timeout=300)
    print(f'hsv-run --duration 1: {time.monotonic() - t0:.1f} s')
    assert RESULTS_HEADER in proc.stdout, proc.stdout[-3000:]
    assert re.search(r'^\| nominal/backstepping/node graph \|', proc.stdout,
                     re.MULTILINE), proc.stdout
    # the bag reads back whole (CRCs checked), with the contract's topics
    check = ('from hsv_bag.rosbag2 import open_bag\n'
             'bag = open_bag("run/bag")\n'
             'print(bag.reader.contents.message_count)\n'
             'print(" ".join(sorted(topic for topic, _type in bag.topics.values())))\n')
    count, topics = _run(_in_workspace(f"python - <<'EOF'\n{check}EOF"), ws, env,
                         timeout=120).stdout.split('\n')[:2]
    assert int(count) > 100, count
    for topic in ('/hsv/fin_cmd', '/hsv/measured', '/clock'):
        assert topic in topics.split(), (topic, topics)
    # the kernels the run compiled are cached beside the installed modules
    assert list((ws / 'install').rglob('*.nbi')), 'no numba cache in the install tree'


# What the caller's shell may hold that the sourced workspace alone must set (or remove).
ROS_VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION', 'RCUTILS_COLORIZED_OUTPUT',
                 'PYTHONUNBUFFERED', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_DEFAULT_PROFILES_FILE', 'ROS_DOMAIN_ID', 'HSV_FASTDDS_PROFILE',
                 'HSV_DDS_INTERFACE')


def _bare(env: dict[str, str]) -> dict[str, str]:
    """``env`` with no ROS variable of the caller's: only ``source install/setup.bash`` sets
    them (no scripts/ros_env.sh, nothing of the repository)."""
    return {k: v for k, v in env.items() if k not in ROS_VARIABLES}


def test_setup_bash_sets_the_loopback_environment(workspace):
    """The hsv_bringup colcon hook: `source install/setup.bash` sets exactly rosenv's variables,
    with the profile installed in share/hsv_bringup/, removes the ones rosenv removes, and
    leaves the domain alone."""
    ws, env = workspace
    env = {**_bare(env), 'ROS_STATIC_PEERS': '192.0.2.1', 'ROS_LOCALHOST_ONLY': '1',
           'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4', 'ROS_DISCOVERY_SERVER': '192.0.2.1:11811'}
    out = _run(_in_workspace('env'), ws, env, timeout=60).stdout
    got = dict(line.split('=', 1) for line in out.splitlines() if '=' in line)
    profile = str(ws / 'install/hsv_bringup/share/hsv_bringup/config/fastdds_localhost.xml')
    assert Path(profile).is_file()
    variables, removed = rosenv.ros_variables({})
    expected = {k: (profile if k in rosenv.PROFILE_VARIABLES else v) for k, v in variables.items()}
    assert {k: got.get(k) for k in expected} == expected
    assert [name for name in removed if name in got] == []
    assert 'ROS_DOMAIN_ID' not in got


def test_hsv_run_in_a_namespace_under_the_sourced_environment_alone(workspace):
    """--namespace and --ros-args from install/, with only the sourced workspace's
    environment: every node in /ns1, the bag's topics under it (/clock global), the debug log
    level reached the nodes."""
    ws, env = workspace
    proc = _run(_in_workspace('install/hsv_bringup/lib/hsv_bringup/hsv-run --duration 1 '
                              '--namespace ns1 --out nsrun --ros-args --log-level debug'),
                ws, _bare(env), timeout=300)
    assert RESULTS_HEADER in proc.stdout, proc.stdout[-3000:]
    check = ('from hsv_bag.rosbag2 import open_bag\n'
             'bag = open_bag("nsrun/bag")\n'
             'print(" ".join(sorted(topic for topic, _type in bag.topics.values())))\n')
    topics = _run(_in_workspace(f"python - <<'EOF'\n{check}EOF"), ws, env,
                  timeout=120).stdout.split()
    assert '/clock' in topics, topics
    for name in ('measured', 'fin_cmd', 'reference', 'eso/estimate'):
        assert f'/ns1/hsv/{name}' in topics, topics
    assert not [t for t in topics if t.startswith('/hsv/')], topics
    assert '/ns1/plant:' in (ws / 'nsrun/params.yaml').read_text()
    assert '[DEBUG]' in (ws / 'nsrun/logs/plant.log').read_text()


def test_hsv_run_rejects_a_bad_namespace_in_one_line(workspace):
    ws, env = workspace
    proc = subprocess.run(_in_workspace('install/hsv_bringup/lib/hsv_bringup/hsv-run '
                                        "--duration 1 --namespace '/a//b' --out badns"),
                          cwd=ws, env=env, capture_output=True, text=True, timeout=120,
                          check=False)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count('\n') == 1 and "--namespace '/a//b'" in proc.stderr, proc.stderr
    assert not (ws / 'badns').exists()


def test_controller_none_says_the_installed_way(workspace):
    """From install/, the line that tells the user how to start their controller names the
    workspace's setup.bash, not the checkout's scripts/ros_env.sh (then Ctrl-C: exit 130)."""
    ws, env = workspace
    proc = subprocess.Popen(_in_workspace('exec install/hsv_bringup/lib/hsv_bringup/hsv-run '
                                          '--controller none --duration 1 --out nonerun'),
                            cwd=ws, env=_bare(env), stderr=subprocess.PIPE, text=True)
    try:
        line = ''
        for line in proc.stderr:
            if 'waiting for your controller' in line:
                break
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert f'{ws}/install/setup.bash sourced (it sets the loopback DDS environment)' in line, line
    assert 'ros_env.sh' not in line, line
    assert proc.returncode == 130


def test_colcon_test_runs_every_packages_tests(workspace):
    ws, env = workspace
    t0 = time.monotonic()
    proc = subprocess.run(['colcon', 'test', '--base-paths', 'src'],
                          cwd=ws, env=env, capture_output=True, text=True, timeout=900,
                          check=False)
    print(f'colcon test: {time.monotonic() - t0:.1f} s')
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-6000:]
    result = subprocess.run(['colcon', 'test-result', '--verbose'], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=120, check=False)
    summary = SUMMARY.search(result.stdout)
    assert summary, result.stdout[-3000:]
    tests, errors, failures, _skipped = map(int, summary.groups())
    assert tests > 0 and errors == 0 and failures == 0 and result.returncode == 0, (
        result.stdout[-6000:])
    for pkg in PACKAGES:     # each package's own tests ran (colcon writes one JUnit file each)
        junit = ws / 'build' / pkg / 'pytest.xml'
        assert junit.is_file(), f'{pkg}: no pytest results (did colcon test run pytest?)'
        suite = ET.parse(junit).getroot()
        suite = suite if suite.tag == 'testsuite' else suite.find('testsuite')
        assert int(suite.get('tests')) > 0, f'{pkg}: colcon test ran no tests'
