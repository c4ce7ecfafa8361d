"""Helpers of the tests of a user's own law (test_own_law_*.py, test_law_conformance.py): the
example package examples/pd_law installed from outside the repository, small broken laws and
a broken package written to a test's directory, and the scripts run with them on PYTHONPATH."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / 'examples' / 'pd_law'
SCRIPT_TIMEOUT_S = 300.0      # one script run of these tests (bootstrap check, start, a short run)


def pip_install_target(package: Path, target: Path) -> Path:
    """``pip install --no-deps --no-build-isolation --target TARGET`` of a copy of ``package``
    (pip builds in the source tree: the copy keeps build/ and *.egg-info out of the repo).
    Offline: --no-index, and the venv's own setuptools builds it."""
    build = target.parent / f'{target.name}-src' / package.name
    shutil.copytree(package, build, ignore=shutil.ignore_patterns('build', '*.egg-info',
                                                                  '__pycache__'))
    proc = subprocess.run([sys.executable, '-m', 'pip', 'install', '--no-deps',
                           '--no-build-isolation', '--no-index', '--quiet',
                           '--disable-pip-version-check', '--target', str(target), str(build)],
                          capture_output=True, text=True, timeout=SCRIPT_TIMEOUT_S)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return target


def with_pythonpath(env: Mapping[str, str], *dirs: Path | str) -> dict[str, str]:
    """``env`` with ``dirs`` first on PYTHONPATH."""
    out = dict(env)
    out['PYTHONPATH'] = os.pathsep.join([*map(str, dirs),
                                         *filter(None, [env.get('PYTHONPATH')])])
    return out


def script(name: str, *args: str, env: Mapping[str, str], cwd: Path | None = None,
           timeout_s: float = SCRIPT_TIMEOUT_S) -> subprocess.CompletedProcess:
    """``scripts/<name>.sh args...`` (stdout and stderr captured as text)."""
    return subprocess.run([str(REPO / 'scripts' / f'{name}.sh'), *args], env=dict(env),
                          cwd=cwd or REPO, capture_output=True, text=True, timeout=timeout_s)


def error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if ': error: ' in line]


# A package whose entry point fails to import (a dependency it does not have).
BROKEN_PACKAGE = {
    'pyproject.toml': '''[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "broken-law"
version = "0.0.1"

[project.entry-points."hsv.laws"]
broken_example = "broken_law:LAW"

[tool.setuptools]
packages = ["broken_law"]
''',
    'broken_law/__init__.py': 'import a_missing_dependency  # noqa: F401\n',
}

_HEAD = '''import dataclasses
import math

from hsv_controller.law import ControlLaw, law_kernel
from hsv_msgs_py.config import param, validate


@dataclasses.dataclass(frozen=True)
class Cfg:
    gain_ps2: float = param(10.0, unit='1/s^2', doc='gain', lo=0.0, hi=100.0)

    def __post_init__(self):
        validate(self)

'''
# module name -> source of a law (module.path:NAME laws, NAME = LAW)
LAW_MODULES = {
    # the kernel reads an input the interface does not have: it does not compile
    'bad_compile': _HEAD + '''
def step(p, s, u, out):
    out[0] = 0.0
    return p[0] * u.no_such_input


LAW = ControlLaw(name='bad_compile', config=Cfg, step=step, internals=(('x', '-'),))
''',
    # compiled by the author for a signature of their own
    'bad_signature': _HEAD + '''
from numba import njit


@njit('float64(float64, float64)')
def step(a, b):
    return a + b


LAW = ControlLaw(name='bad_signature', config=Cfg, step=step, internals=(('x', '-'),))
''',
    # returns (command, state) instead of the command
    'bad_return': _HEAD + '''
def step(p, s, u, out):
    out[0] = 0.0
    return p[0] * (u.phi_r_rad - u.pitch_rad), s


LAW = ControlLaw(name='bad_return', config=Cfg, step=step, internals=(('x', '-'),))
''',
    # a P law that returns NaN from t = 1.23 s on
    'nan_law': _HEAD + '''
@law_kernel
def step(p, s, u, out):
    out[0] = u.t_s
    if u.t_s >= 1.23:
        return math.nan
    return p[0] * (u.phi_r_rad - u.pitch_rad) / u.b0_radps2


LAW = ControlLaw(name='nan_law', config=Cfg, step=step, internals=(('t_s', 's'),))
''',
}


def write_files(root: Path, files: Mapping[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def write_law_modules(root: Path, names: Sequence[str] = tuple(LAW_MODULES)) -> Path:
    return write_files(root, {f'{n}.py': LAW_MODULES[n] for n in names})
