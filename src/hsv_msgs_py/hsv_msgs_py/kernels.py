"""Compiled-kernel conventions and the few kernels several packages share (ROS-free).

Every package keeps its per-sample math in a ``kernels.py`` of ``@njit`` functions on float64,
int64, numpy arrays and NamedTuples: no dataclasses, no Python callables and no exceptions in
the hot path (a kernel returns a status code; the Python layer turns it into a one-line
error). :func:`njit` is the one decorator they use: ``numba.njit(cache=True, nogil=True)``,
never ``fastmath``; a kernel that takes arrays (or NamedTuples holding arrays) is declared
``inline='always'``, because passing arrays through a chain of compiled calls costs a pair of
atomic reference-count updates per array and call (measured: 3 ns against 27 ns for the b0
lookup), which inlining lets numba prune. Without fastmath a compiled kernel computes the same
IEEE operations in the same order as its ``.py_func``, so results are reproducible bit for
bit (tests compare the two). With
``NUMBA_DISABLE_JIT=1`` every kernel runs as plain Python (debugging, coverage).

Shared here because several packages that do not import each other need them:

* :func:`interp_clamped`: piecewise-linear interpolation, constant outside the table (the
  semantics of ``numpy.interp``), for the design schedule, the b0 table and the ADRC gains;
* :class:`B0Table` and :func:`b0_radps2`: the observer's input gain b0 = a4 of eq. (15) as data
  (docs/model.md, "Design schedule"), either a time table from the design schedule or the live
  a4 = q̄ S c̄ c_e / J_z from the dynamic pressure; the observer and the compiled loop read it
  without importing the plant (the laws get b0 from the observer's estimate);
* :func:`seconds`: :func:`hsv_msgs_py.topics.seconds` compiled, the one conversion of a stamp
  to seconds (t_k = seconds(k T_ns)), for the plant and the compiled loop;
* :func:`borrowed`: arrays (and tuples of them) without reference counting, for a loop that
  takes arrays out of its parameters at every step (the compiled loop borrows its arguments
  once for the run: half its time was reference counting before).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hsv_msgs_py import topics as _topics

try:
    import numba as _numba
except ImportError as exc:  # numba is pinned (requirements.lock): never run uncompiled unasked
    raise ImportError('numba is not installed: run scripts/bootstrap.sh (or pip install the '
                      'versions in requirements.lock); NUMBA_DISABLE_JIT=1 runs the kernels '
                      'as plain Python') from exc

__all__ = ['njit', 'borrowed', 'interp_clamped', 'B0Table', 'b0_radps2', 'as_float_array',
           'seconds', 'B0_SCHEDULE', 'B0_LIVE']


def njit(fn=None, **options):
    """``numba.njit(cache=True, nogil=True)``: the project's only kernel decorator."""
    opts = {'cache': True, 'nogil': True, **options}
    if opts.get('fastmath'):
        raise ValueError('fastmath is not allowed: kernels must be reproducible bit for bit')

    def wrap(f):
        return _numba.njit(**opts)(f)
    return wrap if fn is None else wrap(fn)


def borrowed(value):
    """``value`` without reference counts (compiled code; ``value`` itself in plain Python):
    an array becomes a view of the same data, shape and strides with no owner, a tuple
    (NamedTuple) the same tuple of borrowed items; anything else is itself.

    numba counts a reference on an array each time compiled code takes it out of a tuple or
    hands it to a call it cannot see into (a first-class function, such as a law's kernel in
    its slot), and releases it after: an atomic operation each, 8 ns here, and a step of the
    loop took its arrays out of its parameters some forty times (a third of its time). On a
    borrowed view both are a test of a null pointer. The caller keeps ``value`` alive while
    the view is used (the loop borrows its own arguments for the run)."""
    return value


def _borrow(context, builder, ty, value):
    """The borrowed value of ``value`` of numba type ``ty`` (LLVM IR)."""
    from numba.core import cgutils
    if isinstance(ty, _numba.types.Array):
        src = context.make_array(ty)(context, builder, value=value)
        out = context.make_array(ty)(context, builder)
        for name in ('nitems', 'itemsize', 'data', 'shape', 'strides'):
            setattr(out, name, getattr(src, name))
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        return out._getvalue()
    if isinstance(ty, _numba.types.BaseTuple):
        items = [_borrow(context, builder, t, builder.extract_value(value, i))
                 for i, t in enumerate(ty.types)]
        return context.make_tuple(builder, ty, items)
    return value


@_numba.extending.intrinsic
def _borrowed_value(typingctx, value):
    def codegen(context, builder, sig, args):
        return _borrow(context, builder, sig.args[0], args[0])
    return value(value), codegen


@_numba.extending.overload(borrowed, inline='always')
def _borrowed_compiled(value):
    return lambda value: _borrowed_value(value)


# The stamp -> seconds conversion of the topic contract, compiled (not a copy: the same function).
seconds = njit(_topics.seconds)


def as_float_array(values) -> np.ndarray:
    """A writable, C-contiguous float64 copy: the one array type the kernels are compiled for."""
    return np.array(values, dtype=np.float64, order='C', copy=True).reshape(-1)


@njit(inline='always')
def interp_clamped(x, xs, ys):
    """ys interpolated linearly at x between the strictly increasing knots xs; ys[0] before
    xs[0] and ys[-1] after xs[-1] (numpy.interp's semantics). One knot: a constant."""
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:          # bisection: xs[lo] <= x < xs[hi]
        mid = (lo + hi) >> 1
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    w = (x - xs[lo]) / (xs[hi] - xs[lo])
    return ys[lo] + w * (ys[hi] - ys[lo])


B0_SCHEDULE = 0     # b0 from the design schedule, interpolated in time
B0_LIVE = 1         # b0 = a4 from the live dynamic pressure


class B0Table(NamedTuple):
    """The observer's input gain b0 as data.

    ``mode`` B0_SCHEDULE: b0(t) = interp(t; times_s, a4_radps2). B0_LIVE: b0 = gain_per_pa · q̄
    with gain_per_pa = S c̄ c_e / J_z of the nominal vehicle [1/(s² Pa)].
    """

    mode: int
    times_s: np.ndarray
    a4_radps2: np.ndarray
    gain_per_pa: float


@njit(inline='always')
def b0_radps2(table, t_s, qbar_pa):
    """b0 [1/s²] at time t_s [s] and dynamic pressure q̄ [Pa] (q̄ used only in live mode)."""
    if table.mode == B0_LIVE:
        return table.gain_per_pa * qbar_pa
    return interp_clamped(t_s, table.times_s, table.a4_radps2)
