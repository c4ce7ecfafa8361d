"""How a node process ends (hsv_msgs_py.rosnode.run_node), with the ``stopper`` node of
_harness_nodes.py: its exit code and last lines when its job is done, when it fails, when its
close raises, and when the middleware's teardown stalls for good holding the GIL (seen once in
CI inside destroy_node): the exit deadline then ends it with the code it had anyway, after a
stack dump that names the place, long before the supervisor's SIGKILL."""
from __future__ import annotations

import time

import pytest

from hsv_msgs_py import rosnode

pytestmark = pytest.mark.ros

NODES = '_harness_nodes'
# Time for a node to start, stop and be reaped on a loaded machine (the stall case adds the
# deadline's TEARDOWN_EXIT_S); far less than the 30 s the stalled call would take.
END_WITHIN_S = 20.0


def _ended(ros_launch, ending: str) -> tuple[int, str, float]:
    t0 = time.monotonic()
    proc = ros_launch.start_module('stopper', NODES, 'stopper', ending)
    proc.finish(timeout_s=END_WITHIN_S)
    elapsed = time.monotonic() - t0
    assert proc.returncode is not None, f'{ending}: still running after {END_WITHIN_S} s'
    return proc.returncode, proc.output(), elapsed


@pytest.mark.parametrize('ending,code,line', [
    ('finish', 0, 'stopping: finished'),
    ('fail', 3, 'stopper: error: boom'),
    ('close-raises', 1, 'RuntimeError: close broke'),
])
def test_a_node_ends_with_its_code(ros_launch, ending, code, line):
    returncode, output, _ = _ended(ros_launch, ending)
    assert returncode == code, output
    assert line in output
    assert 'Timeout (' not in output        # no stall dump: the teardown was quick


@pytest.mark.parametrize('ending,code', [('teardown-stalls', 0), ('fail-teardown-stalls', 3)])
def test_a_stalled_teardown_ends_with_the_code_after_a_dump(ros_launch, ending, code):
    returncode, output, elapsed = _ended(ros_launch, ending)
    assert returncode == code, output
    assert f'Timeout (0:00:0{rosnode.TEARDOWN_DUMP_S:g})!' in output, output
    assert 'in destroy_node' in output                 # the dump names the stalled call
    assert elapsed >= rosnode.TEARDOWN_EXIT_S
    if code:
        # said before the teardown, so the stall did not swallow it
        assert output.index('stopper: error: boom') < output.index('Timeout (')
