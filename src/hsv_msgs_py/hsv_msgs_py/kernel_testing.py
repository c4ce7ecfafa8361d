"""How every package's tests show that a compiled kernel equals its plain-Python ``.py_func``
(ROS-free; used by the ``test_*_kernels.py`` of each package).

A test module registers input cases per kernel with :class:`KernelCases` and gets two tests
from :meth:`KernelCases.tests`: every ``@njit`` kernel defined in the module under test has
cases, and on each case the compiled result equals the ``.py_func`` result to ``tol`` (0.0:
without fastmath the same IEEE operations run in the same order, so they agree bit for bit).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np

Case = tuple[str, tuple, Callable[[Any], Any] | None]   # (label, args, optional check)


def leaf_difference(a: Any, b: Any) -> float:
    """|a − b| / max(1, |a|, |b|) for numbers (relative above 1, absolute below); NaN equals NaN
    and equal infinities agree; anything else that differs is inf."""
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


class KernelCases:
    """Input cases per kernel of ``module``: ``@cases('name')`` on a function returning a list
    of :data:`Case`."""

    def __init__(self, module: ModuleType, tol: float = 0.0) -> None:
        self.module, self.tol = module, tol
        self.cases: dict[str, Callable[[], list[Case]]] = {}

    def __call__(self, name: str) -> Callable:
        def register(fn: Callable[[], list[Case]]) -> Callable[[], list[Case]]:
            self.cases[name] = fn
            return fn
        return register

    def missing(self) -> set[str]:
        return kernels_of(self.module) ^ set(self.cases)

    def check(self, name: str) -> float:
        """Run kernel ``name`` compiled and as Python on every case; raises AssertionError on a
        difference above ``tol`` or a failed check; returns the largest difference."""
        kernel = getattr(self.module, name)
        worst = 0.0
        for label, args, check in self.cases[name]():
            compiled = kernel(*args)
            d = result_difference(compiled, kernel.py_func(*args))
            assert d <= self.tol, f'{name}, {label}: compiled and py_func differ by {d!r}'
            if check is not None:
                check(compiled)
            worst = max(worst, d)
        return worst
