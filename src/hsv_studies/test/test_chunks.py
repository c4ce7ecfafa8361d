"""The campaign engine's preparation pipeline (hsv_studies.chunks): a run's numbers do not
depend on how its value sets are split into parts or overlapped, an invalid value set keeps its
own index in any part, and the next part is prepared while the one before runs."""
from __future__ import annotations

import threading

import numpy as np

from hsv_studies import campaign_plan
from hsv_studies import chunks as C

SHORT = ['duration_s=2.0']


def _plan(runs=20):
    return campaign_plan.make_plan('disturbed', SHORT, ['backstepping', 'adrc'], runs,
                                   'paper', 3)


def _equal(a, b):
    return all(np.array_equal(a[k], b[k], equal_nan=True) for k in ('acc', 'status', 'done',
                                                                     'env'))


def test_run_values_in_parts_equals_one_batch():
    plan = _plan()
    values = C.chunk_draws(plan, list(range(20)))
    values[13] = {**values[13], 'initial.speed_mps': 100.0}      # no trim there: invalid
    whole = C.run_prepared(plan, C.prepare(plan, values))
    parts = C.run_values(plan, values)
    assert -(-len(values) // max(C.PART_SETS, -(-len(values) // C.MAX_PARTS))) > 1  # split
    assert _equal(whole, parts)
    assert sorted(parts['errors']) == [(0, 13), (1, 13)] == sorted(whole['errors'])
    assert parts['errors'][0, 13].startswith('trim: no trim at altitude')
    assert list(parts['status'][:, 13]) == [C.STATUS_CONFIG] * 2
    assert (parts['status'][:, :13] == 0).all() and (parts['status'][:, 14:] == 0).all()


def test_pipelined_prepares_the_next_part_while_one_runs():
    """run_part(i) waits for prepare_part(i + 1) to be called: without the overlap it would
    wait in vain (and the test fails on its timeout instead of hanging)."""
    prepared = [threading.Event() for _ in range(4)]
    order = []

    def prepare_part(i):
        order.append(('prepare', i))
        prepared[i].set()
        return i

    def run_part(i):
        if i + 1 < len(prepared):
            assert prepared[i + 1].wait(timeout=30.0), f'part {i + 1} not prepared meanwhile'
        order.append(('run', i))
        return 10 * i
    assert list(C.pipelined(range(4), prepare_part, run_part)) == [0, 10, 20, 30]
    assert order.index(('prepare', 1)) < order.index(('run', 0))


def test_pipelined_passes_on_a_failing_part():
    def run_part(i):
        if i == 1:
            raise ValueError('part 1 failed')
        return i
    got = []
    try:
        for r in C.pipelined(range(3), lambda i: i, run_part):
            got.append(r)
    except ValueError as exc:
        assert str(exc) == 'part 1 failed'
    else:
        raise AssertionError('the failure of part 1 was not raised')
    assert got == [0]
