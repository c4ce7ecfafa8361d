"""The control-law interface: what a pitch law declares so that every engine runs it (ROS-free).

A law is a :class:`ControlLaw`: a name, a frozen parameter dataclass declared with
:func:`hsv_msgs_py.config.param` (so scenario YAML, ``--set``, ROS parameter descriptors and
the docs all work for it), ``init(cfg) -> state``, a compiled ``step`` kernel of the one
signature :data:`STEP_SIGNATURE`, and the names and units of its internals. docs/own-law.md
walks through writing one; :mod:`hsv_controller.registry` finds them.

The kernel, called once per sample k (the sample's inputs stamped t_k)::

    fin_cmd_rad = step(params, state, inputs, internals)

* ``params``: float64 array, the law's parameters (:func:`pack_fields` of its dataclass
  unless the law packs its own, e.g. a gain table);
* ``state``: float64 array, the law's own state, updated in place (``init``'s copy per run);
* ``inputs``: :class:`LawInputs` (t, the reference, the measured pitch and rate, the ESO's
  x̂1, x̂2, f̂, b0 and the sample time);
* ``internals``: float64 array of the law's internals at t_k, written by the kernel (recorded
  on ``hsv/controller/internals``);
* returns δz [rad] for [t_k, t_k+1], unsaturated (the plant applies the ±limit, eq. 9).

One fixed signature, so that the compiled loop holds the kernel in a slot typed
``numba.types.FunctionType(STEP_SIGNATURE)``: the loop is compiled once for every law and
loaded from numba's cache, and each law's kernel too (``@law_kernel``: the project's ``njit`` with
this signature). Parameters, state and internals therefore travel as float64 arrays rather than
law-specific NamedTuples (a NamedTuple type in the signature would make the slot's type, and
the loop, one per law).
"""
from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable
from typing import Any, NamedTuple

import numba.experimental.function_type  # noqa: F401  (registers typeof for the slot)
import numpy as np
from numba import types
from numba.core.types import WrapperAddressProtocol

from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.kernels import njit

__all__ = ['LawInputs', 'STEP_SIGNATURE', 'law_kernel', 'ControlLaw', 'LawError', 'LawSlot',
           'pack_fields', 'no_state', 'check_kernel']


class LawError(ConfigError):
    """A law cannot be used (unknown, fails to import or compile, wrong signature). One line."""


class LawInputs(NamedTuple):
    """What a law reads at sample t_k (SI units, radians)."""

    t_s: float                    # t_k [s]
    phi_r_rad: float              # reference pitch φ_r
    phi_r_dot_radps: float        # φ̇_r
    phi_r_ddot_radps2: float      # φ̈_r
    pitch_rad: float              # measured pitch φ
    rate_radps: float             # measured pitch rate ω
    x1_hat_rad: float             # ESO x̂1 (eq. 15)
    x2_hat_radps: float           # ESO x̂2
    f_hat_radps2: float           # ESO x̂3 = f̂, the lumped disturbance estimate
    b0_radps2: float              # b0 = a4, the control gain the ESO uses [1/s²]
    sample_time_s: float          # T


N_INPUTS = len(LawInputs._fields)
_ARRAY = types.float64[::1]
INPUTS_TYPE = types.NamedUniTuple(types.float64, N_INPUTS, LawInputs)
STEP_SIGNATURE = types.float64(_ARRAY, _ARRAY, INPUTS_TYPE, _ARRAY)
SLOT_TYPE = types.FunctionType(STEP_SIGNATURE)


def law_kernel(fn: Callable) -> Any:
    """Compile a law's step kernel with the interface's signature (cached by numba).

    ``error_model='numpy'``: a division by zero gives inf or NaN, which the loop's guard turns
    into a stopped run naming the sample (numba's default Python model would raise, and an
    exception cannot leave a first-class function: it would be printed and ignored). For
    every other operand the result is the same IEEE operation."""
    return njit(signature_or_function=STEP_SIGNATURE, error_model='numpy')(fn)


def _compiled(step: Any, law: str) -> Any:
    """``step`` as a dispatcher compiled for :data:`STEP_SIGNATURE` (a plain function or a
    lazily compiled dispatcher is compiled here); :class:`LawError` naming the law otherwise."""
    from numba.core.dispatcher import Dispatcher
    if isinstance(step, Dispatcher):
        if STEP_SIGNATURE.args in step.signatures:
            return step
        if step.signatures:
            raise LawError(f'law {law}: step kernel is compiled for {step.signatures[0]}, '
                           f'not the interface signature {STEP_SIGNATURE}')
        step = step.py_func
    if not callable(step):
        raise LawError(f'law {law}: step = {step!r} is not a function')
    try:
        return law_kernel(step)
    except Exception as exc:           # numba's TypingError, LoweringError ...
        first = _numba_reason(exc)
        raise LawError(f'law {law}: step kernel does not compile as step(params, state, '
                       f'inputs: LawInputs, internals) -> float: {first}') from None


def _numba_reason(exc: BaseException) -> str:
    """The line of a numba compile error that says what is wrong (not its pipeline banner)."""
    import re
    text = re.sub(r'\x1b\[[0-9;]*m', '', str(exc))
    skip = ('Failed in ', 'During: ', 'File ', '- ', 'Resolution failure', 'This error',
            'Enable logging', 'For further', 'raised from', '^', '[')
    for line in (ln.strip() for ln in text.splitlines()):
        if line and not line.startswith(skip) and not set(line) <= set('-^ '):
            return line[:200]
    return type(exc).__name__


_BOOL_TRUE = 1.0


def pack_fields(cfg: Any, sample_time_s: float) -> np.ndarray:
    """The default parameter array: the dataclass's fields in declaration order, a bool as
    0/1, a string with ``choices`` as its index in them (so a kernel compares integers)."""
    hints = typing.get_type_hints(type(cfg))
    out = []
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if hints[f.name] is bool:
            out.append(_BOOL_TRUE if v else 0.0)
        elif hints[f.name] is str:
            choices = f.metadata['spec'].choices if 'spec' in f.metadata else None
            if not choices:
                raise LawError(f'{type(cfg).__name__}.{f.name}: a string parameter needs '
                               'choices to be packed (or the law packs its own parameters)')
            out.append(float(choices.index(v)))
        elif hints[f.name] in (float, int):
            out.append(float(v))
        else:
            raise LawError(f'{type(cfg).__name__}.{f.name}: only float, int, bool and choice '
                           'fields are packed by default (the law packs its own parameters)')
    return np.array(out, dtype=np.float64)


def no_state(cfg: Any) -> np.ndarray:
    """``init`` of a law without state (an empty array)."""
    return np.zeros(0)


def _describe_default(cfg: Any) -> str:
    return ', '.join(f'{f.name} {getattr(cfg, f.name)!r}' for f in dataclasses.fields(cfg))


@dataclasses.dataclass(frozen=True)
class ControlLaw:
    """A pitch law as every engine runs it (see the module docstring and docs/own-law.md)."""

    name: str                                  # registry name, scenario section, ROS prefix
    config: type                               # frozen dataclass of param() fields, defaults
    step: Any                                  # kernel of STEP_SIGNATURE (compiled on creation)
    internals: tuple[tuple[str, str], ...]     # (name, unit) of each internal, in order
    init: Callable[[Any], np.ndarray] = no_state
    pack: Callable[[Any, float], np.ndarray] = pack_fields
    describe: Callable[[Any], str] | None = None     # one line on a configuration
    doc: str = ''                              # one line, shown in listings and descriptors

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise LawError(f'law name {self.name!r} is not allowed: allowed a Python '
                           'identifier (it names the scenario section and ROS parameters)')
        if not dataclasses.is_dataclass(self.config):
            raise LawError(f'law {self.name}: config = {self.config!r} is not a dataclass')
        try:
            self.config()
        except (TypeError, ConfigError) as exc:
            raise LawError(f'law {self.name}: its config needs a default for every parameter '
                           f'({str(exc).splitlines()[0]})') from None
        pairs = tuple(tuple(p) for p in self.internals)
        if not pairs or any(len(p) != 2 or not all(isinstance(x, str) for x in p)
                            for p in pairs):
            raise LawError(f'law {self.name}: internals = {self.internals!r} is not allowed: '
                           'allowed a non-empty tuple of (name, unit) string pairs')
        names = [p[0] for p in pairs]
        if len(set(names)) != len(names) or not all(n.isidentifier() for n in names):
            raise LawError(f'law {self.name}: internals names {names!r} must be distinct '
                           'identifiers')
        object.__setattr__(self, 'internals', pairs)
        object.__setattr__(self, 'step', _compiled(self.step, self.name))

    @property
    def fields(self) -> tuple[str, ...]:
        """The internals' names (the named vector of ``hsv/controller/internals``)."""
        return tuple(n for n, _ in self.internals)

    def description(self, cfg: Any) -> str:
        """One line on the law and its configuration (``describe``, or the name and the
        parameters)."""
        if self.describe is not None:
            return self.describe(cfg)
        params = _describe_default(cfg)
        return f'{self.name} ({params})' if params else self.name

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(u for _, u in self.internals)

    def arrays(self, cfg: Any, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(params, initial state) of ``cfg`` as the kernel takes them (writable C float64)."""
        if not isinstance(cfg, self.config):
            raise LawError(f'law {self.name}: configuration {cfg!r} is not a {self.config}')
        p = np.array(self.pack(cfg, sample_time_s), dtype=np.float64, copy=True, order='C')
        s = np.array(self.init(cfg), dtype=np.float64, copy=True, order='C')
        if p.ndim != 1 or s.ndim != 1:
            raise LawError(f'law {self.name}: pack and init must return 1-D arrays '
                           f'(got shapes {p.shape} and {s.shape})')
        return p, s


class LawSlot(WrapperAddressProtocol):
    """A law's compiled kernel as a first-class function of type ``FunctionType(
    STEP_SIGNATURE)`` (numba's wrapper-address protocol): the loop that holds it is compiled
    once for every law, and the call is an indirect call (no inlining)."""

    def __init__(self, law: ControlLaw, spec: str | None = None) -> None:
        self.law = law
        self.spec = spec or law.name
        cres = law.step.get_compile_result(STEP_SIGNATURE)
        self._address = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self) -> Any:
        return STEP_SIGNATURE

    def __call__(self, params, state, inputs, internals) -> float:
        """The kernel called from Python (a ``.py_func`` of the loop runs it this way)."""
        return self.law.step(params, state, inputs, internals)

    def __reduce__(self):                       # rebuilt from the registry where unpickled
        from hsv_controller.registry import law_slot
        return law_slot, (self.spec,)


def check_kernel(law: ControlLaw, cfg: Any | None = None,
                 inputs: LawInputs | None = None) -> tuple[float, np.ndarray]:
    """One call of the law's kernel on ``inputs`` (a level-flight sample by default); returns
    (fin_cmd_rad, internals). :class:`LawError` if the command or an internal is not finite."""
    cfg = law.config() if cfg is None else cfg
    p, s = law.arrays(cfg, 0.01)
    u = inputs or LawInputs(0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 5.0, 0.01)
    out = np.full(len(law.internals), np.nan)
    fin = law.step(p, s, u, out)
    if not math.isfinite(fin):
        raise LawError(f'law {law.name}: step returned fin_cmd_rad = {fin!r} on {u}')
    bad = [n for n, v in zip(law.fields, out) if not math.isfinite(v)]
    if bad:
        raise LawError(f'law {law.name}: step left internals {", ".join(bad)} not finite '
                       '(write every declared internal)')
    return fin, out
