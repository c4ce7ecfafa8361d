"""GA re-tuning of the ADRC baseline gains (paper section 4, Table 1) on our vehicle (ROS-free).

The paper's Table 1 gains were "optimized by genetic algorithm (GA) according to the nominal
linearized model and then interpolated" at feature points t = 0, 35, 45, 55, 75, 100, 150 s, on
the paper's own vehicle. This module repeats that on our winged-cone model:

Model per feature point, the nominal small-perturbation model (4)-(6), with x = [Δφ, Δφ̇, Δθ]::

    Δφ̈ = a1 Δφ̇ + a2 Δα + a3 Δα̇ + a4 Δδ     (4)   (a3 = 0 for the winged-cone fits)
    Δθ̇ = a5 Δθ + a6 Δα + a7 Δδ               (5)   (a7 = 0 for the winged-cone fits)
    Δα = Δφ − Δθ                              (6)

discretised exactly under a zero-order hold at 100 Hz (matrix exponential, once per point).

Loop (the same kernels as the real one, compiled:
:func:`hsv_design.tuning_kernels.tuning_loop_step`):
the discrete ESO of :mod:`hsv_eso.kernels` (eq. 15, form ``zoh_current``, ωo = 5 rad/s, b0 = a4,
x̂(0) = 0, fed the *applied* fin), the standard ADRC law ``δ = (kp e + kd ė − f̂)/b0``
(:func:`hsv_controller.kernels.adrc_law`, measured feedback: e, ė from Δφ, Δφ̇), and the fin
saturated at ±30° (applied symmetrically to the deviation Δδ: the trim fin of the winged cone is
under 1°, so the asymmetry is ignored). The optimiser evaluates each generation's population in
one call (:func:`~hsv_design.tuning_kernels.tuning_costs`).

Cost of one (kp, kd) at one point, for a **plain 1° pitch step** at t = 0 (φ̇r = 0, so no
derivative kick; a plain step is the classic GA/ITAE benchmark and the harshest case for the
fin limit, while the smooth reference profiles of the scenarios are easier), horizon 5 s, all
deviations and the ESO starting at zero::

    J = ITAE + w_os · max(0, OS − OS_allow) + w_sat · T_sat

* ITAE = Σ_k t_k |e_k / step| T over the samples t_k = kT ≤ 5 s [s²] (error normalised by the
  step size, so J does not depend on the step's units);
* OS = max_k Δφ_k / step − 1, the overshoot fraction; OS_allow = 5 %, w_os = 10 s² (1 % beyond
  the allowance costs as much as 0.1 s² of ITAE, which is the ITAE of a well-damped response of
  ~5 rad/s bandwidth: overshoot beyond 5 % is effectively forbidden);
* T_sat = T · #{k : |δ_cmd,k| > 30°} [s], w_sat = 1 s (0.1 s of saturation costs 0.1 s²);
* a response that leaves |Δφ| ≤ 100 · step (diverges) costs 1e4 · (2 − k/N): always far worse
  than any stable response, and later divergence is better, which helps the optimiser.

Optimiser: :func:`scipy.optimize.differential_evolution` (an evolutionary algorithm, the
description's "GA"), one independent 2-D search per feature point, ``rng=seed``, ``workers=1``,
``updating='deferred'``, ``vectorized=True`` (a generation in one kernel call),
``polish=False`` (the cost has kinks where saturation starts, and a gradient polish would only
spend evaluations), ``tol=0`` so every run uses exactly ``maxiter`` generations. Same seed, same
budget, same model → same table bit for bit on one machine (another CPU's BLAS rounds scipy's
expm differently, and near-tied selections of the last generations may then go the other way).

Bounds kp ∈ [1, 400] 1/s², kd ∈ [1, 150] 1/s: with f̂ ≈ f the loop is s² + kd s + kp, so
kp ≤ 400 means ωn ≤ 20 rad/s (four times the ESO bandwidth, beyond which the ωo = 5 observer
cannot keep up, and a 1° step already saturates the fin for kp·step/a4 > 30°, i.e. kp > ~85 at
the design point), and kd·T ≤ 1.5 keeps the derivative term inside the discrete stability limit
kd·T < 2 of the sampled double integrator. The box contains all of Table 1 (kp 15–96, kd
9–103), so Table 1 is a candidate of the search and the comparison is fair.

What comes out (shipped tuned_winged_cone.yaml): at every point the optimum sits on the
saturation edge of the step, kp = a4 · 30°/1° (the first command kp·step/b0 just reaches the
limit), with kd ≈ 10–14 1/s (ζ ≈ 0.7). So kp scales with a4, as a schedule should, but it is
tied to the 1° step: larger steps saturate at these gains (the anti-windup is the ESO being fed
the applied fin).

CLI ``hsv-tune-adrc --out PATH [--seed N] [--maxiter N] [--popsize N]`` takes a1..a7 at the
feature points from ``hsv_design.schedule`` and writes a gain table YAML (see
:mod:`hsv_controller.gains`) whose header says how it was made; its ``meta`` keeps the model
coefficients and the per-point costs of the tuned gains and of Table 1.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import math
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from hsv_controller.gains import GainTable, load_gain_table, save_gain_table
from hsv_design import tuning_kernels as K
from hsv_eso.eso import EsoConfig, EsoState, eso_gains
from hsv_msgs_py.config import param, sample_rate_param, validate
from hsv_msgs_py.status import console_entry

__all__ = ['PitchModel', 'TuningConfig', 'StepMetrics', 'PointResult', 'prepare',
           'step_metrics', 'tuning_cost', 'closed_loop_matrix', 'spectral_radius',
           'tune_point', 'tune_table', 'table_costs', 'model_from_meta', 'nominal_schedule',
           'plant_models', 'main',
           'PAPER_FEATURE_TIMES_S']

PAPER_FEATURE_TIMES_S = (0.0, 35.0, 45.0, 55.0, 75.0, 100.0, 150.0)   # Table 1
DIVERGED_RATIO = 100.0          # |Δφ| / step beyond which a response counts as diverged
DIVERGED_COST = 1e4


@dataclasses.dataclass(frozen=True)
class PitchModel:
    """Coefficients a1..a7 of eqs. (4)-(5) at one feature point (see hsv_design.linearize)."""

    a1: float   # [1/s]
    a2: float   # [1/s²]
    a4: float   # [1/s²], also the ESO's and the law's b0
    a5: float   # [1/s]
    a6: float   # [1/s]
    a3: float = 0.0   # [1/s]
    a7: float = 0.0   # [1/s]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                raise ValueError(f'PitchModel.{f.name} = {v!r} is not finite')
        if not self.a4 > 0.0:
            raise ValueError(f'PitchModel.a4 = {self.a4!r} must be > 0 (positive fin, nose-up)')

    @classmethod
    def from_coefficients(cls, coeffs: Any) -> PitchModel:
        """From any object with attributes a1..a7 (e.g. hsv_design's LinearCoefficients)."""
        return cls(**{k: float(getattr(coeffs, k, 0.0))
                      for k in ('a1', 'a2', 'a4', 'a5', 'a6', 'a3', 'a7')})

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """Continuous (A, B) of (4)-(6) in x = [Δφ, Δφ̇, Δθ], u = Δδ (a3 term resolved)."""
        a1, a2, a3, a4, a5, a6, a7 = (self.a1, self.a2, self.a3, self.a4, self.a5, self.a6,
                                      self.a7)
        # Δθ̇ = a6 Δφ + (a5 − a6) Δθ + a7 Δδ ;  Δα̇ = Δφ̇ − Δθ̇
        theta_row = np.array([a6, 0.0, a5 - a6])
        a_mat = np.array([[0.0, 1.0, 0.0],
                          [a2, a1 + a3, -a2],
                          theta_row])
        a_mat[1] -= a3 * theta_row
        b_vec = np.array([0.0, a4 - a3 * a7, a7])
        return a_mat, b_vec


@dataclasses.dataclass(frozen=True)
class TuningConfig:
    """Settings of the ADRC re-tuning (cost, loop, bounds; see the module docstring)."""

    sample_rate_hz: float = sample_rate_param()      # the paper's: 100 Hz
    horizon_s: float = param(5.0, unit='s', doc='step-response horizon of the cost', lo=0.0,
                             lo_open=True, hi=600.0)
    step_deg: float = param(1.0, unit='deg', doc='pitch reference step', lo=0.0, lo_open=True,
                            hi=30.0)
    fin_limit_deg: float = param(30.0, unit='deg', doc='fin limit (paper: 30 deg)', lo=0.0,
                                 lo_open=True, hi=90.0)
    eso_bandwidth_radps: float = param(5.0, unit='rad/s', doc='ESO bandwidth (paper: 5)',
                                       lo=0.0, lo_open=True, hi=1e4)
    eso_form: str = param('zoh_current', doc='discrete ESO form (hsv_eso.eso)',
                          choices=('zoh_current', 'euler'))
    overshoot_allow_pct: float = param(5.0, unit='%', doc='overshoot free of penalty', lo=0.0,
                                       hi=100.0)
    overshoot_weight_s2: float = param(10.0, unit='s^2', doc='cost per unit overshoot '
                                       'fraction beyond the allowance', lo=0.0)
    saturation_weight_s: float = param(1.0, unit='s', doc='cost per second of saturated fin '
                                       'command', lo=0.0)
    kp_min: float = param(1.0, unit='1/s^2', doc='lower bound of kp', lo=0.0, lo_open=True)
    kp_max: float = param(400.0, unit='1/s^2', doc='upper bound of kp', lo=0.0, lo_open=True)
    kd_min: float = param(1.0, unit='1/s', doc='lower bound of kd', lo=0.0, lo_open=True)
    kd_max: float = param(150.0, unit='1/s', doc='upper bound of kd', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        validate(self)
        if self.kp_min >= self.kp_max or self.kd_min >= self.kd_max:
            raise ValueError('TuningConfig: bounds need kp_min < kp_max and kd_min < kd_max')

    @property
    def sample_time_s(self) -> float:
        return 1.0 / self.sample_rate_hz

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return (self.kp_min, self.kp_max), (self.kd_min, self.kd_max)


class _Prepared(NamedTuple):
    """Per-point constants of the loop: ZOH plant (Φ, Γ as arrays), ESO gains, limits."""

    phi: np.ndarray            # 3×3 row-major (9)
    gam: np.ndarray            # 3
    b0: float
    eso_cfg: Any
    eso_gains: Any
    t_s: float
    limit_rad: float
    step_rad: float
    n_steps: int
    cfg: TuningConfig


def prepare(model: PitchModel, cfg: TuningConfig = TuningConfig()) -> _Prepared:
    """Discretise the model (exact ZOH) and build the ESO gains; done once per feature point."""
    from scipy.linalg import expm

    t = cfg.sample_time_s
    a_mat, b_vec = model.state_space()
    aug = np.zeros((4, 4))
    aug[:3, :3] = a_mat
    aug[:3, 3] = b_vec
    ed = expm(aug * t)
    eso_cfg = EsoConfig(bandwidth_radps=cfg.eso_bandwidth_radps, form=cfg.eso_form)
    return _Prepared(np.ascontiguousarray(ed[:3, :3].ravel()), np.ascontiguousarray(ed[:3, 3]),
                     float(model.a4), eso_cfg, eso_gains(eso_cfg, t), t,
                     math.radians(cfg.fin_limit_deg), math.radians(cfg.step_deg),
                     int(round(cfg.horizon_s / t)), cfg)


def _loop_step(p: _Prepared, kp: float, kd: float, ref_rad: float, x1: float, x2: float,
               x3: float, eso: Any, u_prev: float, first: bool):
    """One sample of the tuner's loop (the kernel
    :func:`hsv_design.tuning_kernels.tuning_loop_step`); returns the next loop state and
    δ_cmd."""
    if eso is None:
        eso = EsoState(0.0, 0.0, 0.0, 0.0, 0.0, 0)
    return K.tuning_loop_step(p.phi, p.gam, p.eso_gains, p.b0, float(kp), float(kd),
                              float(ref_rad), float(x1), float(x2), float(x3), eso,
                              float(u_prev), bool(first), p.limit_rad)


class StepMetrics(NamedTuple):
    """Step-response figures of one (kp, kd) at one point (see the module docstring)."""

    itae_s2: float
    overshoot: float         # max Δφ / step − 1 (fraction; negative if it never reaches it)
    saturation_s: float      # time with |δ_cmd| above the fin limit
    diverged: bool
    diverged_at: int         # sample index where |Δφ| left the bound (n_steps if never)


def step_metrics(p: _Prepared, kp: float, kd: float) -> StepMetrics:
    """Simulate the plain step of ``p.cfg`` with gains (kp, kd) (the compiled loop)."""
    return StepMetrics(*K.tuning_step_metrics(p.phi, p.gam, p.eso_gains, p.b0, p.limit_rad,
                                              p.step_rad, p.t_s, p.n_steps, DIVERGED_RATIO,
                                              float(kp), float(kd)))


def tuning_costs(p: _Prepared, kp: np.ndarray, kd: np.ndarray) -> np.ndarray:
    """J of every (kp[i], kd[i]) (see :func:`tuning_cost`), in one kernel call."""
    cfg = p.cfg
    return K.tuning_costs(p.phi, p.gam, p.eso_gains, p.b0, p.limit_rad, p.step_rad, p.t_s,
                          p.n_steps, DIVERGED_RATIO, DIVERGED_COST,
                          0.01 * cfg.overshoot_allow_pct, cfg.overshoot_weight_s2,
                          cfg.saturation_weight_s, np.ascontiguousarray(kp, dtype=np.float64),
                          np.ascontiguousarray(kd, dtype=np.float64))


def tuning_cost(p: _Prepared, kp: float, kd: float) -> float:
    """J = ITAE + w_os max(0, OS − OS_allow) + w_sat T_sat (diverged: 1e4 (2 − k/N))."""
    return float(tuning_costs(p, np.array([float(kp)]), np.array([float(kd)]))[0])


def closed_loop_matrix(p: _Prepared, kp: float, kd: float) -> np.ndarray:
    """8×8 one-sample map of the unsaturated loop (ref = 0) in the state
    [Δφ, Δφ̇, Δθ, x̂1, x̂2, f̂, y_prev, u_prev], built column by column from :func:`_loop_step`
    (the loop is linear while the fin is inside its limit)."""
    eps = 1e-9 * p.limit_rad
    cols = []
    for i in range(8):
        z = [0.0] * 8
        z[i] = eps
        eso = EsoState(z[3], z[4], z[5], z[7], z[6], 1)
        n1, n2, n3, eso1, u, _ = _loop_step(p, kp, kd, 0.0, z[0], z[1], z[2], eso, z[7], False)
        cols.append([n1, n2, n3, eso1.x1_hat_rad, eso1.x2_hat_radps, eso1.f_hat_radps2,
                     eso1.y_rad, u])
    return np.array(cols).T / eps


def spectral_radius(p: _Prepared, kp: float, kd: float) -> float:
    """max |eig| of :func:`closed_loop_matrix`: < 1 iff the sampled linear loop is stable."""
    return float(max(abs(np.linalg.eigvals(closed_loop_matrix(p, kp, kd)))))


class PointResult(NamedTuple):
    """Outcome of :func:`tune_point`."""

    kp: float
    kd: float
    cost: float
    nfev: int


def tune_point(model: PitchModel, cfg: TuningConfig = TuningConfig(), seed: int = 1,
               maxiter: int = 100, popsize: int = 15) -> PointResult:
    """Minimise :func:`tuning_cost` over the (kp, kd) box with differential evolution."""
    from scipy.optimize import differential_evolution

    p = prepare(model, cfg)
    res = differential_evolution(lambda x: tuning_costs(p, x[0], x[1]),
                                 cfg.bounds, rng=seed, maxiter=maxiter, popsize=popsize,
                                 tol=0.0, atol=0.0, polish=False, updating='deferred',
                                 workers=1, init='latinhypercube', vectorized=True)
    kp, kd = float(res.x[0]), float(res.x[1])
    # vectorized: res.nfev counts calls, each evaluating the whole population
    evaluations = int(res.nfev) * popsize * len(cfg.bounds)
    return PointResult(kp, kd, tuning_cost(p, kp, kd), evaluations)


def tune_table(times_s: Sequence[float], models: Sequence[PitchModel],
               cfg: TuningConfig = TuningConfig(), seed: int = 1, maxiter: int = 100,
               popsize: int = 15) -> tuple[GainTable, list[PointResult]]:
    """Tune every feature point independently (same seed for each); returns the table."""
    results = [tune_point(m, cfg, seed, maxiter, popsize) for m in models]
    table = GainTable(tuple(float(t) for t in times_s), tuple(r.kp for r in results),
                      tuple(r.kd for r in results))
    return table, results


def table_costs(table: GainTable, times_s: Sequence[float], models: Sequence[PitchModel],
                cfg: TuningConfig = TuningConfig()) -> list[float]:
    """Cost of ``table.at(t)`` at each feature point's model."""
    out = []
    for t, m in zip(times_s, models):
        kp, kd = table.at(t)
        out.append(tuning_cost(prepare(m, cfg), kp, kd))
    return out


def model_from_meta(entry: Any) -> PitchModel:
    """PitchModel from one ``meta.points[i]`` mapping of a tuned table."""
    return PitchModel(**{k: float(entry[k]) for k in ('a1', 'a2', 'a4', 'a5', 'a6', 'a3', 'a7')})


def nominal_schedule():
    """The :class:`~hsv_design.schedule.DesignSchedule` of the default scenario: the nominal
    vehicle from the default design condition (33 528 m, 4590 m/s, level, trimmed), the default
    reference (reentry profile, T_r = 10 s, around the nominal trim pitch), the paper's feature
    times, flat Earth."""
    from hsv_design.schedule import DesignConfig, DesignSchedule
    from hsv_reference.profiles import ReferenceConfig, make_profile

    design = DesignConfig()
    phi0 = DesignSchedule.nominal_trim(design).pitch_rad
    profile = make_profile(ReferenceConfig(), phi0)
    return DesignSchedule(design, profile.params)


def plant_models(times_s: Sequence[float] | None = None
                 ) -> tuple[tuple[float, ...], list[PitchModel]]:
    """Feature times (the schedule's own if ``times_s`` is None) and a1..a7 there."""
    schedule = nominal_schedule()
    times = schedule.feature_times_s if times_s is None else tuple(float(t) for t in times_s)
    return times, [PitchModel.from_coefficients(schedule.coefficients_at(t)) for t in times]


def _header(args: argparse.Namespace, cfg: TuningConfig, elapsed: float, date: str,
            times: Sequence[float], results: Sequence[Any], paper_costs: Sequence[float]) -> str:
    """The comment block that says how the shipped table was made."""
    command = 'hsv-tune-adrc ' + ' '.join(
        ['--out', args.out, '--seed', str(args.seed), '--maxiter', str(args.maxiter),
         '--popsize', str(args.popsize)])
    return '\n'.join([
        'ADRC gains (standard form, delta = (kp e + kd e_dot - f_hat)/b0) re-tuned on the '
        'winged-cone model',
        'at the feature points of the paper\'s Table 1 (section 4), as the paper did for its '
        'own vehicle.',
        f'Made by: {command}   ({date}, {elapsed:.1f} s)',
        'Model: nominal linearised eqs. (4)-(6) per point, a1..a7 (meta.points) from '
        'hsv_design.schedule.DesignSchedule of the default',
        'scenario (InitialCondition(), reentry reference T_r = 10 s, DesignConfig()), exact ZOH '
        'at 100 Hz;',
        'loop: hsv_eso zoh_current ESO (wo = 5 rad/s, b0 = a4, x_hat(0) = 0, fed the applied '
        'fin), measured feedback, fin +-30 deg.',
        'Cost: plain 1 deg pitch step, 5 s: J = ITAE [s^2, error / step] + 10 s^2 * max(0, '
        'overshoot - 5 %) + 1 s * saturated time [s].',
        f'Optimiser: scipy differential_evolution per point, rng={args.seed}, '
        f'maxiter={args.maxiter}, popsize={args.popsize}, tol=0, polish=False, '
        "updating='deferred', vectorized=True, workers=1;",
        f'bounds kp [{cfg.kp_min:g}, {cfg.kp_max:g}] 1/s^2, kd [{cfg.kd_min:g}, '
        f'{cfg.kd_max:g}] 1/s (justification: hsv_design.tuning docstring).',
        'Per-point cost, tuned vs Table 1 (same loop and cost): ' + ', '.join(
            f'{t:g} s {r.cost:.4g}/{pc:.4g}' for t, r, pc in zip(times, results, paper_costs)),
    ])


def main(argv: Sequence[str] | None = None) -> int:
    """``hsv-tune-adrc --out PATH [--seed N] [--maxiter N] [--popsize N]``."""
    from hsv_msgs_py.status import ArgumentParser
    parser = ArgumentParser(
        prog='hsv-tune-adrc',
        description='Re-tune the ADRC kp, kd at the feature points on the winged-cone model '
                    '(differential evolution; cost in hsv_design.tuning).')
    parser.add_argument('--out', required=True, help='output gain table YAML')
    parser.add_argument('--seed', type=int, default=1, help='optimiser seed (default 1)')
    parser.add_argument('--maxiter', type=int, default=100,
                        help='generations per feature point (default 100)')
    parser.add_argument('--popsize', type=int, default=15,
                        help='population multiplier (x 2 parameters; default 15)')
    args = parser.parse_args(argv)
    if args.maxiter < 1 or args.popsize < 1:
        parser.error('--maxiter and --popsize must be >= 1')
    cfg = TuningConfig()
    times, models = plant_models()
    start = time.perf_counter()
    table, results = tune_table(times, models, cfg, args.seed, args.maxiter, args.popsize)
    elapsed = time.perf_counter() - start
    paper_costs = table_costs(load_gain_table('paper'), times, models, cfg)
    points = [{'t_s': t, **dataclasses.asdict(m), 'cost': r.cost, 'table1_cost': pc,
               'spectral_radius': spectral_radius(prepare(m, cfg), r.kp, r.kd), 'nfev': r.nfev}
              for t, m, r, pc in zip(times, models, results, paper_costs)]
    date = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    meta = {'form': 'standard', 'method': 'differential_evolution', 'seed': args.seed,
            'maxiter': args.maxiter, 'popsize': args.popsize, 'date': date,
            'elapsed_s': round(elapsed, 1), 'tuning_config': dataclasses.asdict(cfg),
            'points': points}
    save_gain_table(GainTable(table.times_s, table.kp, table.kd, meta), args.out,
                    _header(args, cfg, elapsed, date, times, results, paper_costs))
    for t, r, pc in zip(times, results, paper_costs):
        print(f't = {t:6.1f} s  kp = {r.kp:9.4f}  kd = {r.kd:9.4f}  cost = {r.cost:.5f}  '
              f'(Table 1: {pc:.5f})')
    print(f'wrote {args.out} in {elapsed:.1f} s')
    return 0

cli = console_entry(main)     # the console script; a closed pipe ends it quietly (status)

if __name__ == '__main__':
    cli()
