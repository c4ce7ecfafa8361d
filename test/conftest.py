"""Shared fixtures of the process-level tests: ``ros_launch``, a launcher of ROS node processes
on a domain of their own (:mod:`hsv_testing.launch` on the product's supervisor), always shut
down after the test, and ``new_launcher`` for a test that needs launchers of its own.

The children find the repository's sources and this directory's helper nodes
(``python -m _harness_nodes ...``) on their ``PYTHONPATH`` (:data:`SOURCE_PYTHONPATH`), and
start in the repository's root."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from hsv_bringup.supervisor import Supervisor
from hsv_testing.launch import Launcher, launch_fixture

REPO_ROOT = Path(__file__).resolve().parent.parent
# test/ and every Python package directory under src/ (those with a setup.py)
SOURCE_PYTHONPATH = [str(REPO_ROOT / 'test'),
                     *sorted(str(setup.parent) for setup in (REPO_ROOT / 'src').glob('*/setup.py'))]


def _supervisor() -> Supervisor:
    return Supervisor(pythonpath=SOURCE_PYTHONPATH, cwd=REPO_ROOT)


ros_launch = launch_fixture(_supervisor)


@pytest.fixture
def new_launcher() -> Callable[[], Launcher]:
    """A factory of launchers like ``ros_launch``'s, each to be closed by the test (``with``)."""
    return lambda: Launcher(_supervisor())
