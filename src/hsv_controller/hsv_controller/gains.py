"""Time-scheduled ADRC gain tables (kp, kd at feature points) and their YAML files (ROS-free).

The paper's Table 1 gives kp, kd at feature points t = 0, 35, 45, 55, 75, 100, 150 s, "optimized by
genetic algorithm (GA) according to the nominal linearized model and then interpolated" (section
4). :class:`GainTable` holds such a table and interpolates linearly in time, constant outside
the first and last feature point.

YAML file format (keys other than these are an error)::

    times_s: [0.0, 35.0, ...]   # feature points, strictly increasing [s]
    kp: [71.35, 96.30, ...]     # proportional gain at each point (> 0)
    kd: [103.16, 19.25, ...]    # derivative gain at each point (> 0)
    meta: {...}                 # optional free mapping: provenance (source, cost, seed ...)

Units of kp, kd depend on the ADRC form that uses them (:mod:`hsv_controller.adrc`): in the
standard form kp [1/s²], kd [1/s] (closed loop s² + kd s + kp); in the printed form they are
fin radians per radian (per rad/s) of error.

A constant table (:func:`constant_table`) has one feature point: kp, kd at every time.

A result file of the generic tuner (``hsv-tune --law adrc --params kp_ps2,kd_ps ...``,
:mod:`hsv_studies.tune`) is read as a gain table too: its ``config`` mapping (the law's whole
section at the optimum, with ``tuned`` over it) gives ``controller.adrc.kp_ps2`` and
``controller.adrc.kd_ps``, a constant table; the rest of the file (objective, bounds, draws,
command) becomes the table's ``meta``.

Shipped tables (``hsv_controller/gains/``): ``paper`` = paper_table1.yaml (Table 1 verbatim),
``tuned`` = tuned_winged_cone.yaml (``hsv-tune-adrc`` on our winged-cone model's linearisation
per feature point, see :mod:`hsv_design.tuning`), ``retuned`` = retuned_adrc.yaml (constant
kp, kd tuned by ``hsv-tune`` on the nonlinear closed loop over dispersed draws; the command is
in the file).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hsv_msgs_py.config import ConfigError
from hsv_msgs_py.kernels import as_float_array, interp_clamped

__all__ = ['GainTable', 'SHIPPED_TABLES', 'shipped_table_path', 'resolve_gain_table_path',
           'load_gain_table', 'gain_table_from_mapping', 'save_gain_table', 'gain_table_yaml',
           'constant_table', 'TUNED_KP_KEY', 'TUNED_KD_KEY']

GAINS_DIR = Path(__file__).resolve().parent / 'gains'
SHIPPED_TABLES = {'paper': 'paper_table1.yaml', 'tuned': 'tuned_winged_cone.yaml',
                  'retuned': 'retuned_adrc.yaml'}
# The keys of a tuner result file (hsv_studies.tune) that hold constant ADRC gains
TUNED_KP_KEY = 'controller.adrc.kp_ps2'
TUNED_KD_KEY = 'controller.adrc.kd_ps'


@dataclasses.dataclass(frozen=True)
class GainTable:
    """kp, kd at strictly increasing feature times; :meth:`at` interpolates linearly in time."""

    times_s: tuple[float, ...]
    kp: tuple[float, ...]
    kd: tuple[float, ...]
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for name in ('times_s', 'kp', 'kd'):
            values = getattr(self, name)
            if not isinstance(values, tuple):
                object.__setattr__(self, name, values := tuple(values))
            for i, v in enumerate(values):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(f'gain table {name}[{i}] = {v!r} is not a finite number')
            object.__setattr__(self, name, tuple(float(v) for v in values))
        n = len(self.times_s)
        if n == 0:
            raise ConfigError('gain table has no feature points: times_s is empty')
        if len(self.kp) != n or len(self.kd) != n:
            raise ConfigError(f'gain table lengths differ: times_s {n}, kp {len(self.kp)}, '
                              f'kd {len(self.kd)}')
        for i in range(1, n):
            if not self.times_s[i] > self.times_s[i - 1]:
                raise ConfigError(f'gain table times_s must increase strictly: times_s[{i}] = '
                                  f'{self.times_s[i]!r} after {self.times_s[i - 1]!r}')
        for name in ('kp', 'kd'):
            for i, v in enumerate(getattr(self, name)):
                if not v > 0.0:
                    raise ConfigError(f'gain table {name}[{i}] = {v!r} must be positive')

    def at(self, t_s: float) -> tuple[float, float]:
        """(kp, kd) at time ``t_s``: linear between feature points, constant outside (the
        kernel the ADRC law uses, :func:`hsv_controller.kernels.adrc_gains`)."""
        times, kp, kd = self._arrays()
        return interp_clamped(float(t_s), times, kp), interp_clamped(float(t_s), times, kd)

    def _arrays(self):
        arrays = self.__dict__.get('_arrays_cache')
        if arrays is None:
            arrays = (as_float_array(self.times_s), as_float_array(self.kp),
                      as_float_array(self.kd))
            object.__setattr__(self, '_arrays_cache', arrays)
        return arrays


def shipped_table_path(name: str) -> Path:
    """Path of a shipped table ('paper', 'tuned' or 'retuned')."""
    try:
        return GAINS_DIR / SHIPPED_TABLES[name]
    except KeyError:
        raise ConfigError(f'gain table {name!r} is not shipped: allowed '
                          + ', '.join(repr(k) for k in SHIPPED_TABLES)
                          + ' or a path to a .yaml file') from None


def resolve_gain_table_path(name_or_path: str | os.PathLike) -> Path:
    """A shipped table name or a path to a YAML gain table -> its path."""
    text = os.fspath(name_or_path)
    if text in SHIPPED_TABLES:
        return shipped_table_path(text)
    return Path(text)


def constant_table(kp: float, kd: float, meta: Mapping[str, Any] | None = None) -> GainTable:
    """kp, kd at every time: a table of one feature point (t = 0 s; constant outside it)."""
    return GainTable((0.0,), (kp,), (kd,), dict(meta or {}))


def _tuned_table(mapping: Mapping[str, Any], source: str) -> GainTable:
    """The constant table of a tuner result file (see the module docstring)."""
    values: dict[str, Any] = {}
    for part in ('config', 'tuned'):
        given = mapping.get(part) or {}
        if not isinstance(given, Mapping):
            raise ConfigError(f'{source}: {part} must be a mapping of controller.<law>.<key>')
        values.update(given)
    missing = [k for k in (TUNED_KP_KEY, TUNED_KD_KEY) if k not in values]
    if missing:
        raise ConfigError(f'{source}: a tuner result without {missing[0]}: allowed a result '
                          'of hsv-tune --law adrc with gains constant')
    meta = {k: v for k, v in mapping.items() if k not in ('config', 'tuned')}
    try:
        return constant_table(values[TUNED_KP_KEY], values[TUNED_KD_KEY], meta)
    except ConfigError as exc:
        raise ConfigError(f'{source}: {exc}') from None


def gain_table_from_mapping(mapping: Mapping[str, Any], source: str = 'gain table') -> GainTable:
    """Build a :class:`GainTable` from a mapping with keys times_s, kp, kd [, meta], or from
    a tuner result (key ``tuned``: a constant table)."""
    if not isinstance(mapping, Mapping):
        raise ConfigError(f'{source}: expected a mapping with keys times_s, kp, kd')
    if 'tuned' in mapping:
        return _tuned_table(mapping, source)
    allowed = ('times_s', 'kp', 'kd', 'meta')
    unknown = [k for k in mapping if k not in allowed]
    if unknown:
        raise ConfigError(f'{source}: unknown key {unknown[0]!s}: allowed keys are '
                          + ', '.join(allowed))
    missing = [k for k in allowed[:3] if k not in mapping]
    if missing:
        raise ConfigError(f'{source}: missing key {missing[0]}')
    for k in allowed[:3]:
        if not isinstance(mapping[k], (list, tuple)):
            raise ConfigError(f'{source}: {k} = {mapping[k]!r} must be a list')
    meta = mapping.get('meta') or {}
    if not isinstance(meta, Mapping):
        raise ConfigError(f'{source}: meta must be a mapping')
    try:
        return GainTable(tuple(mapping['times_s']), tuple(mapping['kp']), tuple(mapping['kd']),
                         dict(meta))
    except ConfigError as exc:
        raise ConfigError(f'{source}: {exc}') from None


def load_gain_table(name_or_path: str | os.PathLike) -> GainTable:
    """Load 'paper', 'tuned', 'retuned' or a YAML file path; errors name the file. A file is
    parsed once per content version (a campaign loads the same table for every run)."""
    path = resolve_gain_table_path(name_or_path)
    try:
        st = path.stat()
    except OSError as exc:
        raise ConfigError(f'gain table {os.fspath(path)}: cannot read ({exc.strerror})') from None
    return _parse_gain_table(os.fspath(path), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=32)
def _parse_gain_table(path_text: str, _mtime_ns: int, _size: int) -> GainTable:
    import yaml

    path = Path(path_text)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ConfigError(f'gain table {os.fspath(path)}: cannot read ({exc.strerror})') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ConfigError(f'gain table {os.fspath(path)}: not valid YAML') from None
    return gain_table_from_mapping(data, source=f'gain table {os.fspath(path)}')


def _fmt(v: float) -> str:
    return repr(float(v))        # shortest round-trip repr: YAML reads the same float back


def gain_table_yaml(table: GainTable, header: str = '') -> str:
    """YAML text of ``table``, ``header`` lines as comments; floats round-trip bit for bit."""
    import yaml

    lines = [('# ' + ln).rstrip() for ln in header.splitlines()] if header else []
    lines.append('times_s: [' + ', '.join(_fmt(v) for v in table.times_s) + ']  # s')
    lines.append('kp: [' + ', '.join(_fmt(v) for v in table.kp) + ']')
    lines.append('kd: [' + ', '.join(_fmt(v) for v in table.kd) + ']')
    if table.meta:
        lines.append(yaml.safe_dump({'meta': dict(table.meta)}, sort_keys=False,
                                    default_flow_style=False, width=100).rstrip())
    return '\n'.join(lines) + '\n'


def save_gain_table(table: GainTable, path: str | os.PathLike, header: str = '') -> Path:
    """Write ``table`` to ``path`` (see :func:`gain_table_yaml`); returns the path."""
    out = Path(path)
    out.write_text(gain_table_yaml(table, header), encoding='utf-8')
    return out
