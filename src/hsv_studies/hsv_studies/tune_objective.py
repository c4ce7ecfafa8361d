"""The generic tuner's problem, objective and search (ROS-free): differential evolution over any
law's declared real-valued parameters on the nonlinear closed loop (docs/tuning.md).

A candidate is a value for each tuned key ``controller.<law>.<param>``. Its **objective** is the
mean, over the draws, of one number per closed-loop run (the batch engine, the metrics of
:mod:`hsv_bringup.metrics`)::

    J_run = rms_err_deg + SAT_WEIGHT_DEG · sat_duty + FIN_RATE_WEIGHT_S · fin_tv_deg / duration_s

and a run that fails (broke down, or max |e| > FAILURE_ERROR_DEG, or its draw is no valid
scenario) scores ``BREAKDOWN_DEG · (2 − done / samples)`` instead: always above any run that
flies (its RMS error is below its max error, below 5°), and a later breakdown scores better,
which gives the search a slope out of the unstable region.

The **draws** are runs 0 .. N−1 of the dispersion with the tuner's seed (the campaign's rule,
:meth:`hsv_studies.dispersion.Dispersion.draw`: campaign ``--seed S`` draws the same values in
its first N runs), on the scenario with its ``--set`` overrides. Every candidate flies the
same draws (common random numbers: candidates are compared on the same disturbance phases and
vehicles, not on luck).

The **search** is :func:`scipy.optimize.differential_evolution` with ``rng=seed``,
``updating='deferred'``, ``vectorized=True`` (a whole generation, population × draws runs, in
one :func:`hsv_bringup.loop.run_batch` call through :func:`hsv_studies.chunks.run_values`),
``workers=1``, ``polish=False`` (J has kinks where saturation and failures start),
``tol=atol=0`` (every search uses exactly ``maxiter`` generations) and Latin-hypercube
initialisation. Each run's numbers depend on its draw and candidate only (never on the thread
count), the per-candidate sums are taken in draw order: same seed and budget, same result.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hsv_bringup.metrics import FAILURE_ERROR_DEG
from hsv_controller.law import ControlLaw
from hsv_studies.chunks import STATUS_CONFIG, Plan, run_values

# -- the objective's weights (each in degrees of RMS tracking error per unit of its term) ------
# Fin saturation: a saturated fin is an open loop (no authority left for a gust). 1 deg per
# unit duty: a run saturated 1 % of its samples costs 0.01 deg, the whole RMS error of the
# better laws on the disturbed scenario (docs/results.md): saturating is never a cheap way to
# track closer.
SAT_WEIGHT_DEG = 1.0
# Fin activity, the mean |fin rate| = TV(δ) / duration [deg/s]. Any law needs about 2 deg/s on
# the disturbed scenario (the reference and the disturbance), so the term has a floor near
# 0.002 deg. It prices 1 deg/s of extra fin activity at 0.001 deg of RMS error, a tenth of the
# pitch-sensor noise of the 'wide' dispersion (0.01 deg 1-sigma): tracking finer than that is
# not bought with fin motion. A chattering law (a boundary layer too thin for the sample rate,
# a gain beyond the sampled loop's limit) moves the fin thousands of deg/s and scores degrees:
# the paper's actuator is ideal (no rate limit), and without this term a law could buy RMS
# error with chatter that no real fin follows.
FIN_RATE_WEIGHT_S = 1e-3
# A failed run: at least FAILURE_ERROR_DEG (5 deg), above any run that flies.
BREAKDOWN_DEG = FAILURE_ERROR_DEG

DRAWS = 16                 # draws per candidate (the default)
MAXITER = 30               # generations (the default)
POPSIZE = 10               # population members per tuned parameter (scipy's popsize)


@dataclasses.dataclass(frozen=True)
class Problem:
    """What a search needs: the plan (scenario, dispersion, seed, the one law's spec), the
    law, the tuned keys with their bounds and the draws."""

    plan: Plan
    law: ControlLaw
    params: tuple[str, ...]                      # the law's field names
    bounds: tuple[tuple[float, float], ...]
    draws: tuple[dict[str, Any], ...]

    @property
    def keys(self) -> tuple[str, ...]:
        """The scenario keys tuned: ``controller.<law name>.<param>``."""
        return tuple(f'controller.{self.law.name}.{p}' for p in self.params)

    @property
    def spec(self) -> str:
        return self.plan.controllers[0]


def make_problem(plan: Plan, law: ControlLaw, params: Sequence[str],
                 bounds: Sequence[tuple[float, float]], draws: int) -> Problem:
    """The problem of ``plan`` (one controller) with draws 0 .. draws−1 of its seed."""
    values = tuple(plan.parsed.draw(plan.seed, k) for k in range(draws))
    return Problem(plan, law, tuple(params), tuple((float(a), float(b)) for a, b in bounds),
                   values)


def candidate_values(problem: Problem, x: Sequence[float]) -> dict[str, float]:
    """The scenario values of one candidate (a value per tuned key)."""
    return {k: float(v) for k, v in zip(problem.keys, x)}


def run_costs(plan: Plan, out: dict[str, Any]) -> dict[str, np.ndarray]:
    """Per run of :func:`run_values`' output (one controller): J_run and its terms (see the
    module docstring); NaN terms for a failed run."""
    from hsv_bringup import loop as L
    from hsv_bringup.metrics import metrics_from_acc
    from hsv_msgs_py import topics as T

    dt = T.seconds(plan.sample_time_ns)
    duration = plan.base.duration_s
    n = out['acc'].shape[1]
    cost, rms, sat, rate = (np.full(n, math.nan) for _ in range(4))
    failed = np.zeros(n, dtype=bool)
    for i in range(n):
        status, done = int(out['status'][0, i]), int(out['done'][0, i])
        acc = None if status == STATUS_CONFIG else L.acc_of_row(out['acc'][0, i])
        m = None if acc is None or acc.n == 0 else metrics_from_acc(
            acc, dt, broke_down=status != L.STATUS_OK)
        if m is None or m.failed:       # no valid scenario, broke down, or lost the reference
            failed[i] = True
            cost[i] = BREAKDOWN_DEG * (2.0 - (0 if acc is None else done) / plan.samples)
            continue
        rms[i], sat[i], rate[i] = m.rms_err_deg, m.sat_duty, m.fin_tv_deg / duration
        cost[i] = m.rms_err_deg + SAT_WEIGHT_DEG * m.sat_duty + FIN_RATE_WEIGHT_S * rate[i]
    return {'objective': cost, 'rms_err_deg': rms, 'sat_duty': sat, 'fin_rate_degps': rate,
            'failed': failed}


def evaluate(problem: Problem, xs: np.ndarray) -> dict[str, np.ndarray]:
    """Every candidate of ``xs`` (shape (len(params), S), scipy's vectorised layout) on every
    draw, in one batch: per candidate the objective, the mean RMS error, saturation duty and
    fin rate over the draws that flew, and the number of failed runs."""
    xs = np.asarray(xs, dtype=np.float64).reshape(len(problem.params), -1)
    n_cand, n_draws = xs.shape[1], len(problem.draws)
    values = [{**d, **candidate_values(problem, xs[:, j])}
              for j in range(n_cand) for d in problem.draws]
    runs = run_costs(problem.plan, run_values(problem.plan, values))
    shaped = {k: v.reshape(n_cand, n_draws) for k, v in runs.items()}
    out = {'objective': shaped['objective'].mean(axis=1),
           'failed': shaped['failed'].sum(axis=1)}
    for k in ('rms_err_deg', 'sat_duty', 'fin_rate_degps'):
        flew = ~shaped['failed']
        out[k] = np.array([float(np.mean(r[f])) if f.any() else math.nan
                           for r, f in zip(shaped[k], flew)])
    return out


def summary(problem: Problem, x: Sequence[float]) -> dict[str, float | int]:
    """The objective and its terms at one candidate (plain floats, for the result file)."""
    e = evaluate(problem, np.asarray(x, dtype=np.float64).reshape(-1, 1))
    return {'objective': float(e['objective'][0]), 'rms_err_deg': float(e['rms_err_deg'][0]),
            'sat_duty': float(e['sat_duty'][0]), 'fin_rate_degps': float(e['fin_rate_degps'][0]),
            'failed_runs': int(e['failed'][0])}


@dataclasses.dataclass(frozen=True)
class Search:
    """Outcome of :func:`search`."""

    x: tuple[float, ...]            # the best candidate, one value per tuned parameter
    objective: float
    generations: int
    candidates: int                 # candidate evaluations (each flies every draw)
    runs: int                       # closed-loop runs
    wall_s: float


def search(problem: Problem, seed: int, maxiter: int = MAXITER, popsize: int = POPSIZE,
           progress: Callable[[str], None] | None = None) -> Search:
    """Minimise the objective over the bounds (see the module docstring for the settings)."""
    from scipy.optimize import differential_evolution

    candidates = 0
    generation = 0
    t0 = time.perf_counter()

    def cost(xs: np.ndarray) -> np.ndarray:
        nonlocal candidates
        candidates += xs.shape[1] if xs.ndim == 2 else 1
        return evaluate(problem, xs)['objective']

    def report(intermediate_result: Any) -> None:
        nonlocal generation
        generation += 1
        if progress is not None:
            progress(f'generation {generation}/{maxiter}: best objective '
                     f'{intermediate_result.fun:.6g} after {candidates} candidates '
                     f'({time.perf_counter() - t0:.1f} s)')

    res = differential_evolution(cost, problem.bounds, rng=seed, maxiter=maxiter,
                                 popsize=popsize, tol=0.0, atol=0.0, polish=False,
                                 updating='deferred', vectorized=True, workers=1,
                                 init='latinhypercube', callback=report)
    return Search(tuple(float(v) for v in res.x), float(res.fun), generation, candidates,
                  candidates * len(problem.draws), time.perf_counter() - t0)
