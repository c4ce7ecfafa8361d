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
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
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
# run_values prepares its value sets in parts, each while the part before runs: at least
# PART_SETS sets a part (a part's batch is then long beside the threads' start), at most
# MAX_PARTS parts.
PART_SETS = 8
MAX_PARTS = 4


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


@dataclasses.dataclass
class Prepared:
    """The compiled loops of a set of value sets, ready for one batch (:func:`prepare`)."""

    n: int                                       # value sets
    lps: list[L.LoopParams]                      # interleaved: [set 0 law 0, set 0 law 1, ...]
    where: list[tuple[int, int]]                 # (controller, value set) of each loop
    errors: dict[tuple[int, int], str]           # the loops that have no valid scenario


def prepare(plan: Plan, values_list: list[dict[str, Any]]) -> Prepared:
    """Every controller of the plan on each set of values, as :class:`LoopParams` (Python:
    the scenario of each set is validated once, then each controller's nodes and loop). The
    loops are interleaved so that prange's equal parts get equal work."""
    lps, where, errors = [], [], {}
    for i, values in enumerate(values_list):
        try:
            scenario: Scenario | None = run_scenario(plan, values)
        except (ConfigError, ValueError) as exc:
            scenario, why = None, str(exc).splitlines()[0]
        for ci, controller in enumerate(plan.controllers):
            if scenario is None:
                errors[ci, i] = why
                continue
            try:
                lps.append(L.compile_run(node_configs(scenario, controller)))
                where.append((ci, i))
            except (ConfigError, ValueError) as exc:
                errors[ci, i] = str(exc).splitlines()[0]
    return Prepared(len(values_list), lps, where, errors)


def run_prepared(plan: Plan, prep: Prepared, threads: int | None = None) -> dict[str, Any]:
    """The batch of ``prep`` (compiled, over ``threads`` cores; the GIL is released):
    {'acc'|'status'|'done'|'env': arrays indexed [controller, value set, ...], 'errors'}."""
    import numba
    n, nc = prep.n, len(plan.controllers)
    acc = np.full((nc, n, L.N_ACC), np.nan)
    status = np.full((nc, n), STATUS_CONFIG, dtype=np.int64)
    done = np.zeros((nc, n), dtype=np.int64)
    env = np.full((nc, n, plan.windows), np.nan, dtype=np.float32)
    if prep.lps:
        old = numba.get_num_threads()           # (thread-local in numba)
        if threads:
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        try:
            a, s, d, e = L.run_batch(L.batch_list(prep.lps), plan.envelope_every,
                                     plan.windows)
        finally:
            numba.set_num_threads(old)
        ci, i = np.array(prep.where, dtype=np.int64).T
        acc[ci, i], status[ci, i], done[ci, i], env[ci, i] = a, s, d, e
    return {'acc': acc, 'status': status, 'done': done, 'env': env,
            'errors': dict(prep.errors)}


def pipelined(parts: Iterable[Any], prepare_part: Callable[[Any], Any],
              run_part: Callable[[Any], Any]) -> Iterator[Any]:
    """``run_part(prepare_part(p))`` for each part, in order, overlapped: while a worker
    thread runs part i (a compiled batch, which releases the GIL and keeps the cores busy),
    this thread prepares part i + 1 (Python) and then the caller handles part i − 1's result.
    No core waits for the preparation except for the first part's."""
    with ThreadPoolExecutor(1, thread_name_prefix='hsv-batch') as pool:
        pending = None
        for part in parts:
            ready = prepare_part(part)
            if pending is None:
                pending = pool.submit(run_part, ready)
                continue
            done = pending.result()
            pending = pool.submit(run_part, ready)    # before the caller handles ``done``
            yield done
        if pending is not None:
            yield pending.result()


def run_values(plan: Plan, values_list: list[dict[str, Any]], threads: int | None = None
               ) -> dict[str, Any]:
    """Every controller of the plan on each set of values (draws, or a search's population):
    :func:`run_prepared`'s arrays, in parts of PART_SETS value sets, each part prepared while
    the one before runs (:func:`pipelined`)."""
    n = len(values_list)
    size = max(PART_SETS, -(-n // MAX_PARTS))
    starts = list(range(0, n, size)) or [0]
    outs = list(pipelined(starts, lambda a: prepare(plan, values_list[a:a + size]),
                          lambda prep: run_prepared(plan, prep, threads)))
    if len(outs) == 1:
        return outs[0]
    merged = {k: np.concatenate([o[k] for o in outs], axis=1)
              for k in ('acc', 'status', 'done', 'env')}
    merged['errors'] = {(ci, a + i): m for a, o in zip(starts, outs)
                        for (ci, i), m in o['errors'].items()}
    return merged


def run_chunk(plan_key: str, runs: list[int], threads: int | None = None) -> dict[str, Any]:
    """Runs ``runs`` of the plan (``Plan.key()``), every controller: the draws and
    :func:`run_values`' arrays. The executor's unit of work (a Dask task)."""
    plan = _plan_of(plan_key)
    draws = chunk_draws(plan, runs)
    return chunk_output(run_values(plan, draws, threads), runs, draws)


def chunk_draws(plan: Plan, runs: list[int]) -> list[dict[str, Any]]:
    """The drawn values of each run (each run's draw has its own seed)."""
    return [plan.parsed.draw(plan.seed, k) for k in runs]


def chunk_output(out: dict[str, Any], runs: list[int], draws: list[dict[str, Any]]
                 ) -> dict[str, Any]:
    """A chunk's result: the batch's arrays, the run indices and their draws."""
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
