"""Validated, frozen configuration dataclasses shared by every package (ROS-free).

Every configurable value in the project is a field of a frozen dataclass declared with
:func:`param`, which records its unit, a one-line description and its allowed range. From that
one declaration we get:

* validation (:func:`validate`, called from ``__post_init__``) with a one-line error that names
  the key, the bad value and what is allowed;
* loading from YAML mappings that rejects unknown keys (:func:`from_mapping`);
* flat ``a.b.c`` dictionaries for ROS parameters and command-line overrides
  (:func:`flatten`, :func:`from_flat`), and the parameter descriptors the nodes declare.

A field declared ``param(REQUIRED, ...)`` has no default: it is a keyword-only argument of the
dataclass, a mapping without it is a :class:`ConfigError` naming it (:func:`from_mapping`), and a
node declares it as a ROS parameter without a default value, so that a node started without it
stops with that one line (``hsv_msgs_py.rosnode.declare_config``). It is for values that only
the run can give (facts of the vehicle or of the design that a node must not assume, e.g. the
observer's b0), never for settings with a sensible default.

Names carry units (``_s``, ``_deg``, ``_radps`` ...). Person-facing angles are in degrees in the
config; the math reads radians through properties of the dataclass.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import typing
from collections.abc import Mapping
from typing import Any

__all__ = ['ConfigError', 'REQUIRED', 'param', 'field_default', 'validate', 'from_mapping',
           'to_mapping', 'flatten',
           'from_flat', 'FieldSpec', 'parse_override', 'strictly_increasing', 'flatten_mapping',
           'field_spec', 'check_value', 'read_named_yaml', 'shipped_names',
           'sample_rate_param', 'duration_param', 'controllers_param']


class ConfigError(ValueError):
    """A configuration value or key is not allowed. The message is one line."""


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """What :func:`param` records about a field (also used for ROS parameter descriptors)."""

    unit: str
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None

    def allowed(self) -> str:
        """Human-readable allowed set, e.g. ``'(0, 10] s'`` or ``"one of 'a', 'b'"``."""
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.lo is None and self.hi is None:
            return 'any finite value' + (f' [{self.unit}]' if self.unit else '')
        left = '(' if self.lo_open else '['
        right = ')' if self.hi_open else ']'
        lo = '-inf' if self.lo is None else f'{self.lo:g}'
        hi = 'inf' if self.hi is None else f'{self.hi:g}'
        if self.lo is None:
            left = '('
        if self.hi is None:
            right = ')'
        return f'{left}{lo}, {hi}{right}' + (f' {self.unit}' if self.unit else '')


class _Required:
    """The type of :data:`REQUIRED`."""

    def __repr__(self) -> str:
        return 'REQUIRED'


REQUIRED: Any = _Required()   # the "default" of a field that has none (see the module docstring)


def param(default: Any, *, unit: str = '', doc: str, lo: float | None = None,
          hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
          choices: tuple[str, ...] | None = None) -> Any:
    """Declare a configuration field with unit, description and allowed range; ``default``
    :data:`REQUIRED` declares a keyword-only field without a default."""
    spec = FieldSpec(unit=unit, doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
                     choices=choices)
    if default is REQUIRED:
        return dataclasses.field(kw_only=True, metadata={'spec': spec})
    if dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: default, metadata={'spec': spec})
    return dataclasses.field(default=default, metadata={'spec': spec})


def _required(f: dataclasses.Field) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def field_default(f: dataclasses.Field) -> Any:
    """The default of a dataclass field (its factory's value), or :data:`REQUIRED`."""
    if _required(f):
        return REQUIRED
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def strictly_increasing(name: str, values: Any) -> None:
    """Raise :class:`ConfigError` naming the first value of ``values`` not above its
    predecessor (the one check of every table of times in the project)."""
    values = list(values)
    for i in range(1, len(values)):
        if not values[i] > values[i - 1]:
            raise ConfigError(f'{name} = {values!r} must be strictly increasing: {name}[{i}] = '
                              f'{values[i]!r} after {values[i - 1]!r}')


def _open_section(obj: Any) -> bool:
    """A section whose keys are known only at run time (e.g. one per registered control law):
    a class or instance with ``config_section = True`` and ``section_type(key, prefix)`` (the
    type of a sub-section), ``from_config(mapping, prefix, from_mapping)`` and
    ``to_config(to_mapping)``."""
    return getattr(obj, 'config_section', False) is True


@functools.cache
def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)   # evaluating the annotations costs ~0.1 ms a class


def _check_number(path: str, value: Any, spec: FieldSpec) -> None:
    if not math.isfinite(value):
        raise ConfigError(f'{path} = {value!r} is not finite: allowed {spec.allowed()}')
    bad = ((spec.lo is not None and (value < spec.lo or (spec.lo_open and value == spec.lo)))
           or (spec.hi is not None and (value > spec.hi or (spec.hi_open and value == spec.hi))))
    if bad:
        raise ConfigError(f'{path} = {value!r} is out of range: allowed {spec.allowed()}')


def validate(instance: Any, prefix: str = '') -> None:
    """Check every :func:`param` field of a dataclass instance; raise :class:`ConfigError`."""
    types = _field_types(type(instance))
    for f in dataclasses.fields(instance):
        spec = f.metadata.get('spec')
        value = getattr(instance, f.name)
        if spec is None or dataclasses.is_dataclass(value) or _open_section(value):
            continue
        _check_field(prefix + f.name, types[f.name], spec, value)


def _check_field(path: str, hint: Any, spec: FieldSpec, value: Any) -> None:
    """One field's value against its type and spec (one-line :class:`ConfigError`)."""
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f'{path} = {value!r} is not a boolean: allowed true or false')
    elif hint is str:
        if not isinstance(value, str) or (spec.choices is not None
                                          and value not in spec.choices):
            raise ConfigError(f'{path} = {value!r} is not allowed: allowed {spec.allowed()}')
    elif hint in (float, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{path} = {value!r} is not a number: allowed {spec.allowed()}')
        if hint is int and not isinstance(value, int):
            raise ConfigError(f'{path} = {value!r} is not an integer: '
                              f'allowed {spec.allowed()}')
        _check_number(path, value, spec)
    elif typing.get_origin(hint) is tuple:
        if not isinstance(value, tuple):
            raise ConfigError(f'{path} = {value!r} is not a list')
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise ConfigError(f'{path}[{i}] = {item!r} is not a number: '
                                  f'allowed {spec.allowed()}')
            _check_number(f'{path}[{i}]', item, spec)


def _coerce(path: str, hint: Any, value: Any) -> Any:
    """Convert a YAML/CLI value to the field's type (int->float, list->tuple, nested)."""
    if _open_section(hint):
        return hint.from_config(value, path + '.', from_mapping)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, Mapping):
            raise ConfigError(f'{path} = {value!r} must be a mapping of keys')
        return from_mapping(hint, value, prefix=path + '.')
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if hint is float and isinstance(value, str):
        # PyYAML (YAML 1.1) reads 1.5e6 as a string; accept plain numeric strings.
        try:
            return float(value)
        except ValueError:
            return value
    if typing.get_origin(hint) is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f'{path} = {value!r} must be a list')
        (item_hint, *_rest) = typing.get_args(hint)
        return tuple(float(v) if item_hint is float and isinstance(v, int)
                     and not isinstance(v, bool) else v for v in value)
    return value


def field_spec(cls: type, key: str) -> tuple[Any, FieldSpec]:
    """(type, :class:`FieldSpec`) of the leaf ``a.b.c`` of the config dataclass ``cls``;
    an unknown key is a :class:`ConfigError` naming the keys allowed at that level."""
    node, done = cls, []
    for part in key.split('.'):
        if _open_section(node):
            node, spec = node.section_type(part, '.'.join(done) + '.'), None
            done.append(part)
            continue
        if not dataclasses.is_dataclass(node):
            raise ConfigError(f'unknown key {key}: {".".join(done)} is a value, not a section')
        fields = {f.name: f for f in dataclasses.fields(node) if f.init}
        if part not in fields:
            where = '.'.join(done) + '.' if done else ''
            raise ConfigError(f'unknown key {where}{part}: allowed keys here are '
                              + ', '.join(fields))
        hint, spec = _field_types(node)[part], fields[part].metadata.get('spec')
        node = hint
        done.append(part)
    if dataclasses.is_dataclass(node) or spec is None:
        raise ConfigError(f'{key} is a section, not a value')
    return node, spec


def check_value(path: str, hint: Any, spec: FieldSpec, value: Any) -> Any:
    """``value`` coerced to the field's type and checked against its spec (the checks of
    :func:`validate`, for one value); raises :class:`ConfigError`."""
    value = _coerce(path, hint, value)
    _check_field(path, hint, spec, value)
    return value


def from_mapping(cls: type, mapping: Mapping[str, Any], prefix: str = '') -> Any:
    """Build a dataclass from a (nested) mapping; unknown keys are an error naming the key."""
    types = _field_types(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = [k for k in mapping if k not in names]
    if unknown:
        raise ConfigError(f'unknown key {prefix}{unknown[0]!s}: allowed keys here are '
                          + ', '.join(names))
    missing = [f.name for f in dataclasses.fields(cls)
               if f.init and f.name not in mapping and _required(f)]
    if missing:
        if dataclasses.is_dataclass(types[missing[0]]):    # name its first required leaf
            from_mapping(types[missing[0]], {}, prefix=f'{prefix}{missing[0]}.')
        raise ConfigError(f'{prefix}{missing[0]} is required: it has no default'
                          + (f' (also missing: {", ".join(prefix + m for m in missing[1:])})'
                             if missing[1:] else ''))
    kwargs = {k: _coerce(prefix + k, types[k], v) for k, v in mapping.items()}
    try:
        instance = cls(**kwargs)
    except ConfigError as exc:
        if prefix and not str(exc).startswith(prefix):
            raise ConfigError(prefix + str(exc)) from None
        raise
    _check_keys_in_use(instance, kwargs, prefix)
    return instance


def _check_keys_in_use(instance: Any, given: Mapping[str, Any], prefix: str) -> None:
    """A config with ``keys_in_use()`` (fields that depend on a mode) rejects a value, other
    than the default, for a key its mode does not read."""
    keys_in_use = getattr(instance, 'keys_in_use', None)
    if keys_in_use is None:
        return
    used = keys_in_use()
    defaults = {f.name: field_default(f) for f in dataclasses.fields(instance)}
    for key, value in given.items():
        if key not in used and value != defaults[key]:
            mode = ', '.join(f'{k} = {getattr(instance, k)!r}' for k in used[:1])
            raise ConfigError(f'{prefix}{key} = {value!r} is not used with {prefix}{mode}: '
                              f'allowed keys for it are ' + ', '.join(used))


def to_mapping(instance: Any) -> dict[str, Any]:
    """Nested plain dict (tuples as lists) of a config dataclass, for YAML and bag metadata."""
    out: dict[str, Any] = {}
    keys_in_use = getattr(instance, 'keys_in_use', None)
    used = keys_in_use() if keys_in_use is not None else None
    for f in dataclasses.fields(instance):
        if used is not None and f.name not in used:
            continue          # a mode-dependent config shows only the keys its mode reads
        value = getattr(instance, f.name)
        if _open_section(value):
            out[f.name] = value.to_config(to_mapping)
        elif dataclasses.is_dataclass(value):
            out[f.name] = to_mapping(value)
        elif isinstance(value, tuple):
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out


def flatten(instance: Any, prefix: str = '') -> dict[str, Any]:
    """``{'a.b': value}`` for every leaf field (tuples as lists)."""
    return flatten_mapping(to_mapping(instance), prefix)


def flatten_mapping(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """``{'a.b': value}`` for every leaf of a nested mapping (e.g. a scenario read from YAML)."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        out.update(_flatten_value(prefix + str(key), value))
    return out


def _flatten_value(path: str, value: Any) -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_flatten_value(f'{path}.{k}', v))
        return out
    return {path: value}


def _unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for key, value in flat.items():
        node = nested
        *parents, leaf = key.split('.')
        for p in parents:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f'key {key} conflicts with a value at {p}')
        node[leaf] = value
    return nested


def from_flat(cls: type, flat: Mapping[str, Any], base: Any | None = None) -> Any:
    """Build ``cls`` from ``{'a.b': value}`` pairs, on top of ``base`` (defaults if None)."""
    merged = to_mapping(base) if base is not None else {}
    _deep_update(merged, _unflatten(flat))
    return from_mapping(cls, merged)


def _deep_update(target: dict[str, Any], update: Mapping[str, Any]) -> None:
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(target.get(k), dict):
            _deep_update(target[k], v)
        else:
            target[k] = v


def shipped_names(package: str, folder: str) -> list[str]:
    """The ``*.yaml`` files shipped in ``package/folder``, without the suffix."""
    from importlib import resources
    return sorted(p.name[:-5] for p in resources.files(package).joinpath(folder).iterdir()
                  if p.name.endswith('.yaml'))


def read_named_yaml(name_or_path: str, package: str, folder: str, what: str) -> tuple[Any, str]:
    """(parsed YAML, where) of a shipped file by name (``package/folder/NAME.yaml``) or of a
    path; :class:`ConfigError` (one line) for a missing file, an unknown name or bad YAML."""
    import os
    from importlib import resources

    import yaml

    if name_or_path.endswith(('.yaml', '.yml')) or os.path.exists(name_or_path):
        if not os.path.isfile(name_or_path):
            raise ConfigError(f'{what} file {name_or_path} does not exist')
        with open(name_or_path, encoding='utf-8') as f:
            text, where = f.read(), name_or_path
    else:
        res = resources.files(package).joinpath(folder, f'{name_or_path}.yaml')
        if not res.is_file():
            raise ConfigError(f'unknown {what} {name_or_path!r}: allowed '
                              + ', '.join(shipped_names(package, folder))
                              + ' or a path to a .yaml file')
        text, where = res.read_text(), name_or_path
    try:
        return yaml.safe_load(text), where
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = f' line {mark.line + 1}' if mark is not None else ''
        raise ConfigError(f'{what} {where}:{line} is not valid YAML') from None


def parse_override(text: str) -> tuple[str, Any]:
    """Parse a ``key=value`` command-line override; the value is read as YAML (1.5, [1, 2])."""
    import yaml

    key, sep, raw = text.partition('=')
    if not sep or not key.strip():
        raise ConfigError(f'override {text!r} is not of the form key=value')
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ConfigError(f'override {text!r}: value {raw!r} is not valid YAML') from None
    return key.strip(), value


# -- the loop's timing, declared once for the scenario and every node's configuration ---------
def sample_rate_param() -> Any:
    """The ``sample_rate_hz`` field: the loop's sample rate (a rate that divides 1e9 ns,
    checked with the duration by :func:`hsv_msgs_py.topics.check_timing`)."""
    return param(100.0, unit='Hz', doc='loop sample rate', lo=1.0, hi=1e4)


def duration_param() -> Any:
    """The ``duration_s`` field: a run's length, the time of its last sample."""
    return param(150.0, unit='s', doc='run length: the last sample is at this time', lo=0.0,
                 lo_open=True, hi=1e5)


def controllers_param() -> Any:
    """The ``controllers`` field of the nodes that publish the controllers' inputs: how many
    controller nodes subscribe (2 in a run with hand-overs: the one flying and the one on
    standby); their ready gates wait for that many subscriptions."""
    return param(1, doc='controller nodes subscribed to the loop topics (2 with hand-overs)',
                 lo=1, hi=2)
