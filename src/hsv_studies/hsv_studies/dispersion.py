"""Dispersions: which scenario keys a campaign draws, from which distributions (ROS-free).

A dispersion file (``hsv_studies/dispersions/NAME.yaml`` or any path) maps scenario keys to
distributions::

    name: paper
    description: mass and inertia ±20 %, disturbance phase uniform
    parameters:
      plant.mass_scale: {uniform: {lo: 0.8, hi: 1.2}}
      plant.disturbance_phase_rad: {uniform: {lo: 0.0, hi: 6.283185307179586}}
      initial.altitude_m: {normal: {mean: 33528.0, std: 300.0, lo: 32500.0, hi: 34500.0}}
      plant.noise_seed: {integer: {lo: 0, hi: 999999}}
      eso.bandwidth_radps: {choice: [4.0, 5.0, 6.0]}
      plant.fin_limit_deg: {fixed: 30.0}

``uniform`` draws from [lo, hi); ``normal`` from N(mean, std²), truncated to [lo, hi] when
given (by rejection; required when the key's allowed range is bounded); ``integer`` uniformly
from lo..hi inclusive; ``choice`` one of the listed values with equal probability; ``fixed``
always the value. Every key, distribution and bound is checked against the scenario's own
declaration of the key (:func:`hsv_msgs_py.config.field_spec`) before any run starts.

Run ``k`` of a campaign with seed ``s`` draws its values, in the file's key order, from
``numpy.random.default_rng(SeedSequence(s, spawn_key=(k,)))``: the child ``k`` of
``SeedSequence(s).spawn``, computed directly, so a run's draw depends on (s, k) only, never on
how runs are split over cores, chunks or workers.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hsv_msgs_py.config import ConfigError, check_value, field_spec, read_named_yaml

KINDS = ('uniform', 'normal', 'integer', 'choice', 'fixed')
# Keys a campaign cannot draw: every run covers the same time on the same sample grid (the
# envelope and the paired statistics compare sample by sample), and names are labels.
NOT_DISPERSIBLE = ('name', 'description', 'duration_s', 'sample_rate_hz')
MIN_TRUNCATED_MASS = 1e-3   # a truncated normal keeps at least this probability (rejection cost)


@dataclasses.dataclass(frozen=True)
class Distribution:
    """One key's distribution; ``args`` as in the file (lo/hi/mean/std, or the values)."""

    key: str
    kind: str
    lo: float = math.nan
    hi: float = math.nan
    mean: float = math.nan
    std: float = math.nan
    values: tuple[Any, ...] = ()

    def draw(self, rng: np.random.Generator) -> Any:
        if self.kind == 'uniform':
            return float(self.lo + (self.hi - self.lo) * rng.random())
        if self.kind == 'normal':
            while True:          # terminates: the window holds >= MIN_TRUNCATED_MASS
                v = float(rng.normal(self.mean, self.std))
                if not (v < self.lo or v > self.hi):
                    return v
        if self.kind == 'integer':
            return int(rng.integers(int(self.lo), int(self.hi) + 1))
        if self.kind == 'choice':
            return self.values[int(rng.integers(len(self.values)))]
        return self.values[0]

    @property
    def bounds(self) -> tuple[float, float] | None:
        """The box a worst-case search may explore (None: not a continuous range)."""
        if self.kind in ('uniform', 'normal', 'integer'):
            return (self.lo, self.hi)
        return None

    def describe(self) -> str:
        if self.kind == 'uniform':
            return f'uniform [{self.lo:g}, {self.hi:g})'
        if self.kind == 'normal':
            return (f'normal({self.mean:g}, {self.std:g}²)' + (
                f' truncated to [{self.lo:g}, {self.hi:g}]'
                if math.isfinite(self.lo) or math.isfinite(self.hi) else ''))
        if self.kind == 'integer':
            return f'integer {int(self.lo)}..{int(self.hi)}'
        if self.kind == 'choice':
            return 'choice of ' + ', '.join(repr(v) for v in self.values)
        return f'fixed {self.values[0]!r}'


@dataclasses.dataclass(frozen=True)
class Dispersion:
    name: str
    description: str
    parameters: tuple[Distribution, ...]

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(d.key for d in self.parameters)

    def draw(self, seed: int, run: int) -> dict[str, Any]:
        """Run ``run``'s values (see the module docstring for the seeding rule)."""
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(run,)))
        return {d.key: d.draw(rng) for d in self.parameters}

    def to_mapping(self) -> dict[str, Any]:
        return {'name': self.name, 'description': self.description,
                'parameters': {d.key: _spec_mapping(d) for d in self.parameters}}


def _spec_mapping(d: Distribution) -> dict[str, Any]:
    if d.kind in ('choice', 'fixed'):
        return {d.kind: list(d.values) if d.kind == 'choice' else d.values[0]}
    args: dict[str, Any] = {'lo': d.lo, 'hi': d.hi} if d.kind != 'normal' else {
        'mean': d.mean, 'std': d.std}
    if d.kind == 'normal':
        args.update({k: v for k, v in (('lo', d.lo), ('hi', d.hi)) if math.isfinite(v)})
    if d.kind == 'integer':
        args = {'lo': int(d.lo), 'hi': int(d.hi)}
    return {d.kind: args}


def _read(name_or_path: str) -> tuple[Any, str]:
    return read_named_yaml(name_or_path, 'hsv_studies', 'dispersions', 'dispersion')


def load_dispersion(name_or_path: str, scenario_cls: type) -> Dispersion:
    """A dispersion by shipped name or path, every key and bound checked against
    ``scenario_cls`` (the Scenario dataclass); raises :class:`ConfigError` (one line)."""
    data, where = _read(name_or_path)
    try:
        return dispersion_of(data, scenario_cls)
    except ConfigError as exc:
        raise ConfigError(f'dispersion {where}: {exc}') from None


def dispersion_of(data: Any, scenario_cls: type) -> Dispersion:
    if not isinstance(data, Mapping):
        raise ConfigError('must be a mapping with name, description and parameters')
    unknown = [k for k in data if k not in ('name', 'description', 'parameters')]
    if unknown:
        raise ConfigError(f'unknown key {unknown[0]}: allowed keys are name, description, '
                          'parameters')
    params = data.get('parameters')
    if not isinstance(params, Mapping) or not params:
        raise ConfigError('parameters must map at least one scenario key to a distribution')
    dists = tuple(_distribution(str(k), v, scenario_cls) for k, v in params.items())
    return Dispersion(str(data.get('name', 'custom')), str(data.get('description', '')), dists)


def _distribution(key: str, spec: Any, scenario_cls: type) -> Distribution:
    if key in NOT_DISPERSIBLE:
        raise ConfigError(f'{key} cannot be dispersed: every run of a campaign has the same '
                          'duration and sample grid; allowed are the scenario\'s other keys')
    hint, fspec = field_spec(scenario_cls, key)
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in KINDS:
        raise ConfigError(f'{key}: {spec!r} is not a distribution: allowed a mapping with one '
                          'of ' + ', '.join(KINDS))
    kind, args = next(iter(spec.items()))
    if kind in ('choice', 'fixed'):
        values = args if kind == 'choice' else [args]
        if not isinstance(values, list) or not values:
            raise ConfigError(f'{key}: choice needs a non-empty list of values')
        return Distribution(key, kind, values=tuple(check_value(key, hint, fspec, v)
                                                    for v in values))
    numeric = hint is int if kind == 'integer' else hint is float
    if not numeric:
        want = 'an integer key' if kind == 'integer' else 'a real-valued key'
        raise ConfigError(f'{key}: {kind} needs {want}; {key} is {hint.__name__}: use choice '
                          'or fixed')
    return _numeric(key, kind, args, hint, fspec)


def _number(key: str, kind: str, args: Mapping[str, Any], name: str, required: bool) -> float:
    if name not in args:
        if required:
            raise ConfigError(f'{key}: {kind} needs {name}')
        return math.nan
    v = args[name]
    if isinstance(v, str):           # PyYAML (YAML 1.1) reads 5.0e5 as a string
        try:
            v = float(v)
        except ValueError:
            pass
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f'{key}: {kind} {name} = {v!r} is not a finite number')
    return float(v)


def _numeric(key: str, kind: str, args: Any, hint: Any, fspec: Any) -> Distribution:
    names = {'uniform': ('lo', 'hi'), 'integer': ('lo', 'hi'),
             'normal': ('mean', 'std', 'lo', 'hi')}[kind]
    if not isinstance(args, Mapping) or any(k not in names for k in args):
        raise ConfigError(f'{key}: {kind} takes a mapping of ' + ', '.join(names))
    req = kind != 'normal'
    lo, hi = (_number(key, kind, args, n, req) for n in ('lo', 'hi'))
    if kind == 'integer' and not (lo.is_integer() and hi.is_integer()):
        raise ConfigError(f'{key}: integer bounds must be whole numbers, got {lo:g}, {hi:g}')
    if kind == 'normal':
        mean, std = (_number(key, kind, args, n, True) for n in ('mean', 'std'))
        if not std > 0:
            raise ConfigError(f'{key}: normal std = {std:g} must be > 0')
        bounded = fspec.lo is not None or fspec.hi is not None
        if bounded and not (math.isfinite(lo) and math.isfinite(hi)):
            raise ConfigError(f'{key}: normal needs lo and hi inside the allowed range '
                              f'{fspec.allowed()} (a normal is unbounded)')
        lo = -math.inf if math.isnan(lo) else lo
        hi = math.inf if math.isnan(hi) else hi
        _check_mass(key, mean, std, lo, hi)
    else:
        mean = std = math.nan
    if not lo < hi:
        raise ConfigError(f'{key}: {kind} needs lo < hi, got lo = {lo:g}, hi = {hi:g}')
    for bound in (lo, hi):
        if math.isfinite(bound):
            check_value(key, hint, fspec, int(bound) if kind == 'integer' else bound)
    return Distribution(key, kind, lo=lo, hi=hi, mean=mean, std=std)


def _check_mass(key: str, mean: float, std: float, lo: float, hi: float) -> None:
    def cdf(x: float) -> float:
        return 0.5 * math.erfc(-(x - mean) / (std * math.sqrt(2.0)))
    if cdf(hi) - cdf(lo) < MIN_TRUNCATED_MASS:
        raise ConfigError(f'{key}: normal({mean:g}, {std:g}²) has less than '
                          f'{MIN_TRUNCATED_MASS:g} of its probability in [{lo:g}, {hi:g}]')
