"""Worst-case search: differential evolution over the dispersion box, per law (ROS-free).

Random sampling estimates how often a law does badly; the search asks how badly it can do
inside the same box. For each controller, :func:`search` maximises the peak tracking error
max |e| over the real-valued dispersed keys (uniform and normal: their [lo, hi] bounds),
holding every other drawn key (integer seeds, choices, fixed values) at the campaign's worst
draw for that law, whose values also seed the initial population (``x0``), so the search
starts from the campaign's answer and can only improve on it. Each generation's population is
evaluated as one batch on the compiled loop (``vectorized=True``, ``updating='deferred'``).
A run that breaks down scores BROKE_DOWN_DEG (it is the worst case if one exists).
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hsv_studies.chunks import Plan, peak_errors, run_values

BROKE_DOWN_DEG = 1e3
GENERATIONS = 25
POPULATION_PER_DIM = 8      # scipy's popsize: the population has this many members per key


@dataclasses.dataclass(frozen=True)
class WorstCase:
    controller: str
    keys: tuple[str, ...]            # the keys searched
    values: dict[str, Any]           # the worst case found (searched and held keys)
    peak_err_deg: float
    campaign_run: int                # the campaign's worst draw for this law
    campaign_peak_err_deg: float
    evaluations: int
    wall_s: float

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def search(plan: Plan, controller: str, start_values: dict[str, Any], start_run: int,
           start_peak_deg: float, generations: int = GENERATIONS,
           progress: Callable[[str], None] | None = None) -> WorstCase:
    from scipy.optimize import differential_evolution

    dists = [d for d in plan.parsed.parameters if d.kind in ('uniform', 'normal')]
    keys = tuple(d.key for d in dists)
    one = dataclasses.replace(plan, controllers=(controller,))
    if not keys:
        return WorstCase(controller, (), dict(start_values), start_peak_deg, start_run,
                         start_peak_deg, 0, 0.0)
    bounds = [(d.lo, d.hi) for d in dists]
    evaluations = 0
    t0 = time.perf_counter()

    def values_of(x: np.ndarray) -> dict[str, Any]:
        return {**start_values, **{k: float(v) for k, v in zip(keys, x)}}

    def cost(xs: np.ndarray) -> np.ndarray:        # xs: (keys, population)
        nonlocal evaluations
        pop = [values_of(xs[:, j]) for j in range(xs.shape[1])]
        evaluations += len(pop)
        peak = np.minimum(peak_errors(one, run_values(one, pop))[0], BROKE_DOWN_DEG)
        return -peak

    def report(intermediate_result: Any) -> None:
        if progress is not None:
            progress(f'{controller}: worst peak error so far {-intermediate_result.fun:.4g} '
                     f'deg after {evaluations} runs')

    x0 = np.clip([float(start_values[k]) for k in keys], [b[0] for b in bounds],
                 [b[1] for b in bounds])
    res = differential_evolution(cost, bounds, vectorized=True, updating='deferred',
                                 popsize=POPULATION_PER_DIM, maxiter=generations, tol=0.0,
                                 atol=0.0, rng=plan.seed, polish=False, x0=x0,
                                 init='latinhypercube', callback=report)
    found = -float(res.fun)
    return WorstCase(controller, keys, values_of(res.x), found if found < BROKE_DOWN_DEG
                     else math.inf, start_run, start_peak_deg, evaluations,
                     time.perf_counter() - t0)
