"""How a test shows that a compiled kernel equals its plain-Python ``.py_func`` (ROS-free;
used by the ``test_*_kernels.py`` of every package, and by yours for a law of your own).

A test module keeps input cases per kernel and checks that every ``@njit`` kernel defined in the
module under test has cases (:func:`kernels_of`) and that on each case the compiled result
equals the ``.py_func`` result (:func:`assert_compiled_equals_py_func`, tolerance 0.0: without
fastmath the same IEEE operations run in the same order, so they agree bit for bit)::

    from hsv_testing.kernels import assert_compiled_equals_py_func, case_registry, kernels_of
    import my_law.kernels as K

    CASES, cases = case_registry()

    @cases('my_command')
    def _my_command():
        return [('nominal', (0.1, 0.0, 2.8))]      # (label, args[, check(result)])

    def test_every_kernel_has_cases():
        assert kernels_of(K) == set(CASES)

    def test_compiled_equals_py_func():
        for name, make in CASES.items():
            assert assert_compiled_equals_py_func(K, name, make()) == 0.0
"""
from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import numpy as np

__all__ = ['leaf_difference', 'result_difference', 'kernels_of', 'case_registry',
           'assert_compiled_equals_py_func']


def leaf_difference(a: Any, b: Any) -> float:
    """|a − b| / max(1, |a|, |b|) for numbers (relative above 1, absolute below); NaN equals NaN
    and equal infinities agree; anything else that differs is inf."""
    if a is b:
        return 0.0                     # one object (e.g. the same law kernel in both)
    a_bool, b_bool = isinstance(a, (bool, np.bool_)), isinstance(b, (bool, np.bool_))
    if a_bool or b_bool:
        return 0.0 if a_bool and b_bool and bool(a) == bool(b) else math.inf
    a, b = float(a), float(b)
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return abs(a - b) / max(1.0, abs(a), abs(b))


def result_difference(compiled: Any, plain: Any) -> float:
    """Largest leaf difference of two kernel results (tuples and NamedTuples field by field,
    arrays element by element); inf on a different structure or NamedTuple class."""
    if isinstance(compiled, tuple) or isinstance(plain, tuple):
        if type(compiled) is not type(plain) and (hasattr(compiled, '_fields')
                                                 or hasattr(plain, '_fields')):
            return math.inf
        if not (isinstance(compiled, tuple) and isinstance(plain, tuple)) \
                or len(compiled) != len(plain):
            return math.inf
        return max((result_difference(a, b) for a, b in zip(compiled, plain)), default=0.0)
    if isinstance(compiled, np.ndarray) or isinstance(plain, np.ndarray):
        a, b = np.asarray(compiled), np.asarray(plain)
        if a.shape != b.shape:
            return math.inf
        return max((leaf_difference(x, y) for x, y in zip(a.ravel(), b.ravel())), default=0.0)
    return leaf_difference(compiled, plain)


def kernels_of(module: ModuleType) -> set[str]:
    """Names of the compiled kernels defined in ``module`` (not the ones it imports)."""
    return {name for name, obj in vars(module).items()
            if hasattr(obj, 'py_func') and obj.py_func.__module__ == module.__name__}


def case_registry() -> tuple[dict[str, Any], Any]:
    """(CASES, cases): ``@cases('kernel_name')`` on a function returning a kernel's inputs
    stores it in ``CASES['kernel_name']``."""
    registry: dict[str, Any] = {}

    def cases(name: str) -> Any:
        def register(fn: Any) -> Any:
            registry[name] = fn
            return fn
        return register
    return registry, cases


def assert_compiled_equals_py_func(module: ModuleType, name: str, inputs: list,
                                   tol: float = 0.0) -> float:
    """Run kernel ``name`` of ``module`` compiled and as its ``.py_func`` on every input
    ``(label, args[, check])``; AssertionError on a difference above ``tol`` or a failed
    check. Returns the largest difference (0.0 when they agree bit for bit). Each side gets
    its own copy of ``args``, and the arguments are compared after the call too: a kernel that
    updates an array in place (a law's state and internals) is checked on what it wrote."""
    import copy
    kernel = getattr(module, name)
    worst = 0.0
    for label, args, *check in inputs:
        args_c, args_p = copy.deepcopy(args), copy.deepcopy(args)
        compiled = kernel(*args_c)
        d = result_difference((compiled, args_c), (kernel.py_func(*args_p), args_p))
        assert d <= tol, f'{name}, {label}: compiled and py_func differ by {d!r}'
        if check and check[0] is not None:
            check[0](compiled)
        worst = max(worst, d)
    return worst
