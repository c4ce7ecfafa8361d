"""A chunk of campaign runs: draws -> scenarios -> compiled loops -> one batch (ROS-free).

:func:`run_chunk` is what every executor calls: the campaign in this process, or a Dask worker
on another machine. It takes plain data (the :class:`Plan` as a mapping, run indices) and
returns plain arrays, so it pickles; its results depend on the plan and the run indices only
(each run's draw has its own seed, each run its own compiled loop), never on the chunking, the
thread count or the worker. The per-run path is the offline runner's (:func:`scenario_of`,
:func:`node_configs`, :func:`compile_loop`), so a run re-done with the offline runner or the
node graph gives the same metrics bit for bit.

Controllers are named by their law *spec* (:mod:`hsv_controller.registry`: a shipped name, an
``hsv.laws`` entry point or ``module.path:NAME``). Every :class:`Plan`, wherever it is made
(the command, ``campaign.yaml`` for ``--resume`` and ``--rerun``, a Dask task's plan key),
resolves its controllers first (:func:`resolve_controllers`): a ``module.path:NAME`` law is
imported, and its scenario section ``controller.<name>.*`` known, before any scenario or
dispersion of the plan is parsed. A Dask worker therefore imports the same modules: a
``module.path:NAME`` law must be importable there too.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
from typing import Any

import numpy as np

from hsv_bringup import loop as L
from hsv_bringup.scenario import Scenario, node_configs, scenario_of
from hsv_controller.law import ControlLaw
from hsv_controller.registry import get_law
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError
from hsv_studies.dispersion import Dispersion, dispersion_of

STATUS_CONFIG = -1     # the drawn scenario was not valid (e.g. no trim): no run, metrics NaN


def resolve_controllers(specs: tuple[str, ...] | list[str]) -> tuple[ControlLaw, ...]:
    """The law of each controller spec, in order (:func:`hsv_controller.registry.get_law`;
    imports a ``module.path:NAME`` law). ConfigError (one line) for none, a spec that is not
    a law, or two specs of the same law."""
    if not specs:
        raise ConfigError('no controller given: allowed a comma-separated list of laws')
    laws: list[ControlLaw] = []
    for spec in specs:
        law = get_law(spec)                      # LawError (a ConfigError): one line
        twin = next((s for s, other in zip(specs, laws) if other is law), None)
        if twin is not None:
            what = f'{spec} is given twice' if twin == spec else \
                f'{twin} and {spec} are the same law ({law.name})'
            raise ConfigError(f'{what}: allowed each law once (every law flies every draw)')
        laws.append(law)
    return tuple(laws)


@dataclasses.dataclass(frozen=True)
class Plan:
    """Everything that defines a campaign's numbers (stored as campaign.yaml)."""

    scenario: dict[str, Any]           # the base scenario's mapping, --set overrides applied
    scenario_source: str               # where it came from (shown in reports)
    dispersion: dict[str, Any]         # the dispersion's mapping (validated)
    controllers: tuple[str, ...]       # law specs, flown in this order on every draw
    runs: int
    seed: int
    envelope_period_s: float           # the decimated |e| trace keeps the max of each window

    def __post_init__(self) -> None:
        resolve_controllers(self.controllers)    # before any scenario of the plan is parsed

    def to_mapping(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d['controllers'] = list(self.controllers)
        return d

    @classmethod
    def from_mapping(cls, d: dict[str, Any]) -> Plan:
        return cls(**{**d, 'controllers': tuple(d['controllers'])})

    @functools.cached_property
    def parsed(self) -> Dispersion:
        return dispersion_of(self.dispersion, Scenario)

    @functools.cached_property
    def base(self) -> Scenario:
        return scenario_of(self.scenario, self.scenario_source)

    @property
    def sample_time_ns(self) -> int:
        return T.sample_time_ns(self.base.sample_rate_hz)

    @property
    def samples(self) -> int:
        return T.final_step(self.base.duration_s, self.sample_time_ns) + 1

    @property
    def envelope_every(self) -> int:
        """Samples per envelope window."""
        return max(1, round(self.envelope_period_s * self.base.sample_rate_hz))

    @property
    def windows(self) -> int:
        return -(-self.samples // self.envelope_every)

    def key(self) -> str:
        """The plan as JSON, keys in their given order (the draw order is the dispersion's
        key order: sorting would change every draw)."""
        return json.dumps(self.to_mapping())


@functools.lru_cache(maxsize=4)
def _plan_of(key: str) -> Plan:
    return Plan.from_mapping(json.loads(key))


def run_scenario(plan: Plan, values: dict[str, Any]) -> Scenario:
    """The scenario of one draw (the base with the drawn values set)."""
    return scenario_of(plan.scenario, plan.scenario_source, values)


def loop_params(plan: Plan, values: dict[str, Any], controller: str) -> L.LoopParams:
    c = node_configs(run_scenario(plan, values), controller)
    return L.compile_run(c)


def run_values(plan: Plan, values_list: list[dict[str, Any]], threads: int | None = None
               ) -> dict[str, Any]:
    """Every controller of the plan on each set of values (draws, or a search's population):
    {'acc'|'status'|'done'|'env': arrays indexed [controller, value set, ...],
    'errors': {(ci, i): message}}."""
    import numba
    n, nc = len(values_list), len(plan.controllers)
    acc = np.full((nc, n, L.N_ACC), np.nan)
    status = np.full((nc, n), STATUS_CONFIG, dtype=np.int64)
    done = np.zeros((nc, n), dtype=np.int64)
    env = np.full((nc, n, plan.windows), np.nan, dtype=np.float32)
    errors: dict[tuple[int, int], str] = {}
    lps, where = [], []
    for i, values in enumerate(values_list):      # interleaved: prange splits the list into
        for ci, controller in enumerate(plan.controllers):   # equal parts, one per thread
            try:
                lps.append(loop_params(plan, values, controller))
                where.append((ci, i))
            except (ConfigError, ValueError) as exc:
                errors[ci, i] = str(exc).splitlines()[0]
    if lps:
        old = numba.get_num_threads()
        if threads:
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        try:
            a, s, d, e = L.run_batch(L.batch_list(lps), plan.envelope_every, plan.windows)
        finally:
            numba.set_num_threads(old)
        for j, (ci, i) in enumerate(where):
            acc[ci, i], status[ci, i], done[ci, i] = a[j], s[j], d[j]
            env[ci, i] = e[j]
    return {'acc': acc, 'status': status, 'done': done, 'env': env, 'errors': errors}


def run_chunk(plan_key: str, runs: list[int], threads: int | None = None) -> dict[str, Any]:
    """Runs ``runs`` of the plan (``Plan.key()``), every controller: the draws and
    :func:`run_values`' arrays. The executor's unit of work (a Dask task)."""
    plan = _plan_of(plan_key)
    draws = [plan.parsed.draw(plan.seed, k) for k in runs]
    out = run_values(plan, draws, threads)
    out['runs'] = np.asarray(runs, dtype=np.int64)
    out['draws'] = draws
    return out


def chunk_metrics(plan: Plan, out: dict[str, Any]) -> list[list[Any]]:
    """Per controller, per run: the :class:`~hsv_bringup.metrics.Metrics` (None when the
    draw gave no valid scenario)."""
    from hsv_bringup.metrics import metrics_from_acc
    dt = T.seconds(plan.sample_time_ns)
    rows = []
    for ci in range(len(plan.controllers)):
        per = []
        for i in range(out['acc'].shape[1]):
            st = int(out['status'][ci, i])
            per.append(None if st == STATUS_CONFIG else metrics_from_acc(
                L.acc_of_row(out['acc'][ci, i]), dt, broke_down=st != L.STATUS_OK))
        rows.append(per)
    return rows


def peak_errors(plan: Plan, out: dict[str, Any]) -> np.ndarray:
    """max |e| [deg] per controller and value set; inf for a run that broke down or had no
    valid scenario (what a worst-case search maximises)."""
    peak = np.where(out['status'] == L.STATUS_OK, out['acc'][:, :, 2], math.inf)
    return np.where(np.isnan(peak), math.inf, peak)
