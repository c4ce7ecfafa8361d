"""Where laws come from (ROS-free): the shipped ones, the ``hsv.laws`` entry points of any
installed package, and ``module.path:NAME`` on the Python path.

A controller is named on every command line and in every plan by a *spec*: a registered name
(``backstepping``, ``adrc``, ``sliding_mode``, an entry point's name such as ``pd_example``) or
``module.path:NAME``, the attribute NAME of an importable module. :func:`get_law` turns a spec
into its :class:`~hsv_controller.law.ControlLaw` (once per process); every error is one
:class:`~hsv_controller.law.LawError` line naming the law.
"""
from __future__ import annotations

import dataclasses
import functools
import importlib
from importlib import metadata
from typing import Any

from hsv_controller.law import ControlLaw, LawError, LawSlot
from hsv_msgs_py.config import REQUIRED, param, strictly_increasing, validate

ENTRY_POINT_GROUP = 'hsv.laws'
# name -> module whose LAW it is (imported only when asked for)
SHIPPED = {'backstepping': 'hsv_controller.backstepping', 'adrc': 'hsv_controller.adrc',
           'sliding_mode': 'hsv_controller.sliding_mode'}

_loaded: dict[str, ControlLaw] = {}         # law.name -> law, every law this process loaded


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def law_names() -> tuple[str, ...]:
    """Every registered name: the shipped laws, then the entry points (not imported)."""
    extra = sorted(n for n in _entry_points() if n not in SHIPPED)
    return tuple(SHIPPED) + tuple(extra)


def allowed() -> str:
    return ', '.join(law_names()) + ' or module.path:NAME'


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {text[0]}' if text else type(exc).__name__


def _import_attr(module: str, attr: str, what: str) -> Any:
    try:
        mod = importlib.import_module(module)
    except LawError:
        raise
    except Exception as exc:            # an import of the user's code: any error is one line
        raise LawError(f'law {what}: importing {module} failed: {_first_line(exc)}') from None
    try:
        return getattr(mod, attr)
    except AttributeError:
        raise LawError(f'law {what}: module {module} has no attribute {attr}') from None


def _as_law(obj: Any, what: str) -> ControlLaw:
    law = getattr(obj, 'LAW', obj) if not isinstance(obj, ControlLaw) else obj
    if not isinstance(law, ControlLaw):
        raise LawError(f'law {what}: {obj!r} is not a hsv_controller.law.ControlLaw')
    return law


@functools.cache
def get_law(spec: str) -> ControlLaw:
    """The law of ``spec`` (see the module docstring); :class:`LawError` if there is none."""
    if not isinstance(spec, str) or not spec.strip():
        raise LawError(f'controller {spec!r} is not allowed: allowed {allowed()}')
    if spec in _loaded:
        return _loaded[spec]
    if ':' in spec:
        module, _, attr = spec.partition(':')
        if not module or not attr.isidentifier():
            raise LawError(f'controller {spec!r} is not allowed: allowed {allowed()}')
        law = _as_law(_import_attr(module, attr, spec), spec)
    elif spec in SHIPPED:
        law = _as_law(importlib.import_module(SHIPPED[spec]), spec)
    else:
        ep = _entry_points().get(spec)
        if ep is None:
            raise LawError(f'law {spec!r} is not registered: allowed {allowed()}')
        module, _, attr = ep.value.partition(':')
        law = _as_law(_import_attr(module.strip(), attr.strip() or 'LAW', spec), spec)
        if law.name != spec:
            raise LawError(f'law {spec}: entry point {ep.value} gives a law named '
                           f'{law.name!r} (the entry point must carry the law\'s name)')
    other = _loaded.get(law.name)
    if other is not None and other is not law:
        raise LawError(f'law {spec}: its name {law.name!r} is already taken by another law')
    _loaded[law.name] = law
    return law


def loaded(name: str) -> ControlLaw | None:
    """The law named ``name`` if this process has loaded it (by any spec), else None."""
    if name in _loaded:
        return _loaded[name]
    if name in SHIPPED or name in _entry_points():
        return get_law(name)
    return None


@functools.cache
def law_slot(spec: str) -> LawSlot:
    """The first-class function the compiled loop holds for ``spec``'s kernel."""
    return LawSlot(get_law(spec), spec)


SWITCH_KEY = 'switch'       # controller.switch: the hand-overs of a run (docs/control.md)


@dataclasses.dataclass(frozen=True)
class SwitchEvent:
    """One hand-over: from the sample at or after ``at_s`` the law ``to`` flies the loop."""

    at_s: float = param(REQUIRED, unit='s', doc='hand-over time: the first sample at or after '
                        'it is the new law\'s', lo=0.0, lo_open=True, hi=1e5)
    to: str = param(REQUIRED, doc='the law that takes over (registered name or '
                    'module.path:NAME)')

    def __post_init__(self) -> None:
        validate(self)
        get_law(self.to)                          # LawError: one line naming it


class LawSections:
    """The scenario's ``controller:`` section: one sub-section per law, by the law's name
    (``controller.backstepping.c1``, ``controller.pd_example.kp_ps2`` ...). A law without a
    sub-section runs with its defaults. Keys are checked against the laws this process knows
    (shipped, entry points, and any ``module.path:NAME`` already loaded); each sub-section is
    the law's validated dataclass. Immutable and hashable like the dataclasses around it."""

    config_section = True                 # hsv_msgs_py.config's protocol for open sections

    def __init__(self, given: dict[str, Any] | None = None,
                 switch: tuple[SwitchEvent, ...] = ()) -> None:
        # a sub-section equal to the law's defaults is the same as none (one value, one form)
        self._given = {k: v for k, v in (given or {}).items() if v != type(v)()}
        self.switch = tuple(switch)

    @classmethod
    def section_type(cls, key: str, prefix: str = '') -> type:
        if key == SWITCH_KEY:
            raise LawError(f'{prefix}{key} is a list of hand-overs ([{{at_s: S, to: LAW}}, ...]), '
                           'not a section')
        law = loaded(key)
        if law is None:
            names = list(law_names()) + [n for n in _loaded if n not in law_names()]
            raise LawError(f'unknown key {prefix}{key}: allowed keys here are the laws '
                           + ', '.join(names) + ' (a module.path:NAME law once it is named by '
                           '--controller)')
        return law.config

    @classmethod
    def from_config(cls, mapping: Any, prefix: str, build: Any) -> LawSections:
        """Build from a mapping; ``build(cls, mapping, prefix)`` is config.from_mapping."""
        if not hasattr(mapping, 'items'):
            raise LawError(f'{prefix.rstrip(".")} = {mapping!r} must be a mapping of laws')
        given, switch = {}, ()
        for key, value in mapping.items():
            if key == SWITCH_KEY:
                switch = _switch_of(value, f'{prefix}{key}', build)
                continue
            typ = cls.section_type(str(key), prefix)
            if isinstance(value, typ):
                given[key] = value
                continue
            if not hasattr(value, 'items'):
                raise LawError(f'{prefix}{key} = {value!r} must be a mapping of keys')
            given[key] = build(typ, value, prefix=f'{prefix}{key}.')
        return cls(given, switch)

    def to_config(self, dump: Any) -> dict[str, Any]:
        """The shipped laws' sections, then the others given (``dump``: config.to_mapping)."""
        names = list(SHIPPED) + [n for n in self._given if n not in SHIPPED]
        out = {n: dump(self.get(n)) for n in names}
        if self.switch:
            out[SWITCH_KEY] = [dump(e) for e in self.switch]
        return out

    def get(self, name: str) -> Any:
        if name in self._given:
            return self._given[name]
        law = loaded(name)
        if law is None:
            raise LawError(f'controller section {name!r}: no such law: allowed {allowed()}')
        return law.config()

    def __getattr__(self, name: str) -> Any:
        if name.startswith('_'):
            raise AttributeError(name)
        return self.get(name)

    def _key(self) -> tuple:
        return tuple(sorted(self._given.items(), key=lambda kv: kv[0])), self.switch

    def __eq__(self, other: object) -> bool:
        return isinstance(other, LawSections) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        return f'LawSections({self._given!r}, switch={self.switch!r})'


def _switch_of(value: Any, path: str, build: Any) -> tuple[SwitchEvent, ...]:
    """The hand-overs of ``controller.switch`` (a list of {at_s, to}), times increasing."""
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        raise LawError(f'{path} = {value!r} must be a list of hand-overs [{{at_s: S, to: LAW}}]')
    events = []
    for i, item in enumerate(value):
        if not hasattr(item, 'items'):
            raise LawError(f'{path}[{i}] = {item!r} must be a mapping {{at_s: S, to: LAW}}')
        events.append(build(SwitchEvent, item, prefix=f'{path}[{i}].'))
    strictly_increasing(f'{path} at_s', [e.at_s for e in events])
    return tuple(events)
