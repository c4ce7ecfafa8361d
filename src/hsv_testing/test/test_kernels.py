"""hsv_testing.kernels: the differences it measures and the failures it reports (no compiled
code needed: a "kernel" here is any callable with a ``py_func``)."""
from __future__ import annotations

import math
import types
from typing import NamedTuple

import numpy as np
import pytest

from hsv_testing.kernels import (
    assert_compiled_equals_py_func,
    case_registry,
    kernels_of,
    leaf_difference,
    result_difference,
)


class A(NamedTuple):
    x: float
    y: float


class B(NamedTuple):
    x: float
    y: float


class FakeKernel:
    """A compiled kernel's stand-in: calling it runs ``compiled``; ``py_func`` is the plain one."""

    def __init__(self, compiled, py_func):
        self._compiled, self.py_func = compiled, py_func

    def __call__(self, *args):
        return self._compiled(*args)


@pytest.mark.parametrize('a, b, expected', [
    (1.0, 1.0, 0.0), (math.nan, math.nan, 0.0), (math.inf, math.inf, 0.0),
    (math.inf, -math.inf, math.inf), (1.0, math.nan, math.inf), (True, True, 0.0),
    (True, 1.0, math.inf), (np.bool_(False), False, 0.0),
    (1e-3, 2e-3, 1e-3),            # absolute below 1
    (100.0, 101.0, 1.0 / 101.0),   # relative above 1
])
def test_leaf_difference(a, b, expected):
    assert leaf_difference(a, b) == expected


def test_result_difference_compares_structures_field_by_field():
    assert result_difference(A(1.0, 2.0), A(1.0, 2.0)) == 0.0
    assert result_difference(A(1.0, 2.0), A(1.0, 2.5)) == 0.5 / 2.5
    assert result_difference(A(1.0, 2.0), B(1.0, 2.0)) == math.inf      # another NamedTuple
    assert result_difference((1.0, 2.0), (1.0,)) == math.inf
    assert result_difference((1.0, (2.0, 3.0)), (1.0, (2.0, 3.0))) == 0.0
    assert result_difference(np.zeros(3), np.zeros(4)) == math.inf
    assert result_difference(np.array([1.0, math.nan]), np.array([1.0, math.nan])) == 0.0
    assert result_difference(np.array([0.0, 0.25]), np.array([0.0, 0.0])) == 0.25


def test_result_difference_sees_every_kind_of_difference():
    """The comparison helper itself: one ulp, NaN vs a number, inf vs a number, a bool, an
    array element, a length and a NamedTuple class all count; NaN vs NaN does not."""
    one = 1.0
    assert result_difference((one, 2.0), (one, 2.0)) == 0.0
    assert result_difference(A(math.nan, 1.0), A(math.nan, 1.0)) == 0.0
    assert result_difference(A(math.inf, 1.0), A(math.inf, 1.0)) == 0.0
    assert 0.0 < result_difference(A(one, 0.0), A(math.nextafter(one, 2.0), 0.0)) < 1e-15
    assert result_difference(1e-300, 0.0) > 0.0
    for a, b in ((A(math.nan, 1.0), A(0.0, 1.0)), (math.inf, 1e308), (-math.inf, math.inf),
                 (True, False), (True, 1.0), (A(1.0, 2.0), B(1.0, 2.0)), ((1.0,), (1.0, 2.0)),
                 (np.array([1.0, 2.0]), np.array([1.0, 3.0])), (np.zeros(2), np.zeros(3))):
        assert result_difference(a, b) > 0.0, (a, b)


def test_kernels_of_names_only_the_kernels_defined_in_the_module():
    module = types.ModuleType('my_law')

    def own(x):
        return x
    own.__module__ = 'my_law'

    def imported(x):
        return x
    imported.__module__ = 'somewhere_else'
    module.own = FakeKernel(own, own)
    module.imported = FakeKernel(imported, imported)
    module.plain = own                                   # no py_func: not a kernel
    assert kernels_of(module) == {'own'}


def test_assert_compiled_equals_py_func_reports_the_case_and_runs_the_checks():
    module = types.ModuleType('my_law')
    module.double = FakeKernel(lambda x: 2.0 * x, lambda x: 2.0 * x)
    module.off = FakeKernel(lambda x: x + 1e-9, lambda x: x)
    seen = []
    assert assert_compiled_equals_py_func(
        module, 'double', [('one', (1.0,), seen.append), ('two', (2.0,))]) == 0.0
    assert seen == [2.0]
    with pytest.raises(AssertionError, match=r'off, tiny: compiled and py_func differ by'):
        assert_compiled_equals_py_func(module, 'off', [('tiny', (1.0,))])
    assert assert_compiled_equals_py_func(module, 'off', [('tiny', (1.0,))], tol=1e-6) > 0.0

    def fails(_result):
        raise AssertionError('the check ran')
    with pytest.raises(AssertionError, match='the check ran'):
        assert_compiled_equals_py_func(module, 'double', [('one', (1.0,), fails)])


def test_case_registry_stores_the_case_functions_by_kernel_name():
    cases_by_name, cases = case_registry()

    @cases('double')
    def _double():
        return [('one', (1.0,))]

    assert cases_by_name == {'double': _double}
    assert case_registry()[0] == {}                       # each registry is its own
