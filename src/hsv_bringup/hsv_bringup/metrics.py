"""Tracking and control metrics of a run: one accumulating kernel for every path (ROS-free).

The compiled closed loop (:mod:`hsv_bringup.loop`) and the batch engine accumulate the metrics
sample by sample with :func:`metrics_accumulate`; a recorded run (a bag read back, a cropped
span in ``compare``) goes through the same kernel over its arrays (:func:`metrics_of_arrays`),
so a run's metrics are identical bit for bit whichever way they were obtained. Definitions (sums
on the sample grid, rectangle rule, T = sample period, over every sample of the run including
t = 0; docs/metrics.md):

=================  =============================================================  ==========
metric             definition                                                     unit
=================  =============================================================  ==========
rms_err_deg        sqrt(Σ e² / N), e = φ_r − φ with the TRUE pitch φ              deg
max_err_deg        max |e|                                                        deg
iae_deg_s          Σ |e| T                                                        deg·s
ise_deg2_s         Σ e² T                                                         deg²·s
itae_deg_s2        Σ t |e| T                                                      deg·s²
energy_deg2_s      Σ δ² T, δ = applied fin σ(δ)δ at t_k (the fin held over the    deg²·s
                   sample that ended; at t = 0 the trim fin)
fin_tv_deg         Σ |δ_k − δ_k−1| (total variation of the applied fin, chatter)  deg
sat_duty           fraction of samples with |δ| at the fin limit (within 1e-9)     1
fhat_err_rms       sqrt(Σ (f̂ − f)² / N), ESO estimate against the true f          rad/s²
=================  =============================================================  ==========

The true f is itself a metric of the run, not a plant output: the lumped disturbance of eqs.
(7)-(8) as the ESO (eq. 15) with its input gain b0 sees it, f = ω̇(t_k⁻) − b0(t_k) δ_k, from
recorded physical quantities (ω̇ and the applied fin of ``hsv/true_state``) and the b0 the
observer used (``hsv/eso/estimate``): :func:`true_lumped_disturbance`, the one kernel for the
compiled loop, the recorded runs and the figures.

Beside them: ``duration_s`` and ``samples``; ``validity`` (bits of the winged-cone fit box the
true state left, with the first time each bound was crossed: ``outside_fit_box`` in the tables);
``failed`` (see :data:`FAILURE_ERROR_DEG`).
"""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from hsv_msgs_py.kernels import njit
from hsv_plant import kernels as PK
from hsv_plant.vehicle import BOX_NAMES, FIT_BOX

DEG_PER_RAD = 180.0 / math.pi
SAT_REL_TOL = 1e-9  # |δ| within this relative distance of the limit counts as saturated
# A run "fails" when the loop broke down (the plant left its model: NaN, V <= 0, altitude out
# of the atmosphere) or the tracking error exceeded this bound at any sample. 5° is more than 20
# times the worst peak error of either law in the paper's three sets (0.24°, docs/results.md)
# and 9 times the worst of the 1000-draw paper campaign (0.55°): beyond it, the loop has lost
# the reference, not merely tracked it poorly.
FAILURE_ERROR_DEG = 5.0
# Two runs' values of a metric within this relative distance are a tie: no run "wins" on it
# (control energies of 64.0 and 64.3 deg² s differ by 0.5 %: a tie). Paired campaigns give
# the significance of smaller differences.
TIE_REL = 0.01

COLUMNS = (
    ('rms_err_deg', 'RMS e [deg]', 'min'),
    ('max_err_deg', 'max abs e [deg]', 'min'),
    ('iae_deg_s', 'IAE [deg s]', 'min'),
    ('ise_deg2_s', 'ISE [deg² s]', 'min'),
    ('itae_deg_s2', 'ITAE [deg s²]', 'min'),
    ('energy_deg2_s', '∫δ² [deg² s]', 'min'),
    ('fin_tv_deg', 'TV(δ) [deg]', 'min'),
    ('sat_duty', 'sat. duty', 'min'),
    ('fhat_err_rms', 'RMS(f̂−f) [rad/s²]', 'min'),
)
METRIC_KEYS = tuple(k for k, _, _ in COLUMNS)


class MetricsAcc(NamedTuple):
    """Running sums of the metrics (kernel state)."""

    n: int
    sum_e2_deg2: float
    max_abs_e_deg: float
    sum_abs_e_deg: float
    sum_t_abs_e_deg_s: float
    sum_fin2_deg2: float
    tv_deg: float
    prev_fin_deg: float
    saturated: int
    sum_ferr2: float
    t_first_s: float
    t_last_s: float
    box_mask: int               # fit-box bits the true state has been outside of
    t_alpha_s: float            # first time outside, per bit (NaN: never)
    t_mach_s: float
    t_altitude_s: float


@njit
def true_lumped_disturbance(pitch_accel_radps2, fin_applied_rad, b0_radps2):
    """f = ω̇ − b0 δ [rad/s²]: the lumped disturbance of eqs. (7)-(8) as the ESO with input
    gain b0 sees it, from the pitch acceleration ω̇(t_k⁻) and the fin applied over
    [t_k−1, t_k] of ``hsv/true_state`` and the b0(t_k) of ``hsv/eso/estimate``; elementwise on
    arrays (a recorded run)."""
    return pitch_accel_radps2 - b0_radps2 * fin_applied_rad


@njit
def metrics_init():
    nan = math.nan
    return MetricsAcc(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, nan, nan, 0, nan, nan, nan)


@njit
def metrics_accumulate(acc, t_s, phi_r_rad, pitch_rad, fin_applied_rad, f_hat, f_true,
                       fin_limit_rad, alpha_rad, mach, altitude_m, box):
    """``acc`` with one more sample (see the module docstring for the definitions)."""
    e = (phi_r_rad - pitch_rad) * DEG_PER_RAD
    fin = fin_applied_rad * DEG_PER_RAD
    abs_e = abs(e)
    ferr = f_hat - f_true
    max_abs = acc.max_abs_e_deg
    if abs_e > max_abs or math.isnan(abs_e):      # a NaN stays in the maximum for good
        max_abs = abs_e
    tv = acc.tv_deg + abs(fin - acc.prev_fin_deg) if acc.n > 0 else 0.0
    sat = acc.saturated + (1 if abs(fin_applied_rad) >= fin_limit_rad * (1 - SAT_REL_TOL) else 0)
    mask = PK.validity_mask(alpha_rad, mach, altitude_m, box)
    new = mask & ~acc.box_mask
    t_alpha = t_s if new & PK.BOX_ALPHA else acc.t_alpha_s
    t_mach = t_s if new & PK.BOX_MACH else acc.t_mach_s
    t_alt = t_s if new & PK.BOX_ALTITUDE else acc.t_altitude_s
    return MetricsAcc(acc.n + 1, acc.sum_e2_deg2 + e * e, max_abs, acc.sum_abs_e_deg + abs_e,
                      acc.sum_t_abs_e_deg_s + t_s * abs_e, acc.sum_fin2_deg2 + fin * fin, tv,
                      fin, sat, acc.sum_ferr2 + ferr * ferr,
                      t_s if acc.n == 0 else acc.t_first_s, t_s, acc.box_mask | mask, t_alpha,
                      t_mach, t_alt)


@njit
def metrics_values(acc, dt_s):
    """(rms, max, IAE, ISE, ITAE, energy, TV, sat duty, f̂ error RMS) of the accumulated run
    (NaN for a run without a complete sample, e.g. a law that failed at t = 0)."""
    n = acc.n
    if n == 0:
        nan = math.nan
        return nan, nan, nan, nan, nan, nan, nan, nan, nan
    return (math.sqrt(acc.sum_e2_deg2 / n), acc.max_abs_e_deg, acc.sum_abs_e_deg * dt_s,
            acc.sum_e2_deg2 * dt_s, acc.sum_t_abs_e_deg_s * dt_s, acc.sum_fin2_deg2 * dt_s,
            acc.tv_deg, acc.saturated / n, math.sqrt(acc.sum_ferr2 / n))


@njit
def metrics_of_arrays(t_s, phi_r_rad, pitch_rad, fin_applied_rad, f_hat, f_true, fin_limit_rad,
                      alpha_rad, mach, altitude_m, box):
    """The accumulator after every sample of the arrays, in order (the recorded-run path)."""
    acc = metrics_init()
    for k in range(t_s.shape[0]):
        acc = metrics_accumulate(acc, t_s[k], phi_r_rad[k], pitch_rad[k], fin_applied_rad[k],
                                 f_hat[k], f_true[k], fin_limit_rad, alpha_rad[k], mach[k],
                                 altitude_m[k], box)
    return acc


@dataclasses.dataclass(frozen=True)
class Metrics:
    rms_err_deg: float
    max_err_deg: float
    iae_deg_s: float
    ise_deg2_s: float
    itae_deg_s2: float
    energy_deg2_s: float
    fin_tv_deg: float
    sat_duty: float
    fhat_err_rms: float
    duration_s: float
    samples: int
    outside_fit_box: tuple[str, ...] = ()    # e.g. ('alpha from t = 1.640 s',)
    failed: bool = False

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d['outside_fit_box'] = list(self.outside_fit_box)
        return d

    @property
    def valid(self) -> bool:
        """True if the true state stayed inside the winged-cone fit box."""
        return not self.outside_fit_box


def box_times(acc: MetricsAcc) -> tuple[str, ...]:
    """'alpha from t = 1.640 s', ... for each fit-box bound the run crossed."""
    times = {'alpha': acc.t_alpha_s, 'Mach': acc.t_mach_s, 'altitude': acc.t_altitude_s}
    return tuple(f'{name} from t = {times[name]:.3f} s' for bit, name in BOX_NAMES
                 if acc.box_mask & bit)


def metrics_from_acc(acc: MetricsAcc, dt_s: float, broke_down: bool = False) -> Metrics:
    values = metrics_values(acc, dt_s)
    failed = broke_down or not values[1] <= FAILURE_ERROR_DEG
    return Metrics(*(float(v) for v in values), duration_s=float(acc.t_last_s - acc.t_first_s),
                   samples=int(acc.n), outside_fit_box=box_times(acc), failed=bool(failed))


def recorded_lumped_disturbance(true_state: dict[str, np.ndarray],
                                estimate: dict[str, np.ndarray]) -> np.ndarray:
    """The true f of every recorded sample (:func:`true_lumped_disturbance` on the arrays of
    ``hsv/true_state`` and ``hsv/eso/estimate``, one row per sample)."""
    return true_lumped_disturbance(*(np.ascontiguousarray(a, dtype=np.float64) for a in (
        true_state['pitch_accel_radps2'], true_state['fin_applied_rad'],
        estimate['b0_radps2'])))


def compute_metrics(t_s: np.ndarray, phi_r_rad: np.ndarray, true_state: dict[str, np.ndarray],
                    estimate: dict[str, np.ndarray], fin_limit_rad: float,
                    dt_s: float) -> Metrics:
    """Metrics of recorded arrays (a run read back from its bag)."""
    ts = true_state
    acc = metrics_of_arrays(*(np.ascontiguousarray(a, dtype=np.float64) for a in (
        t_s, phi_r_rad, ts['pitch_rad'], ts['fin_applied_rad'], estimate['f_hat_radps2'],
        recorded_lumped_disturbance(ts, estimate))), float(fin_limit_rad),
        *(np.ascontiguousarray(ts[k], dtype=np.float64)
          for k in ('alpha_rad', 'mach', 'altitude_m')), FIT_BOX)
    return metrics_from_acc(acc, dt_s)


def format_table(rows: list[tuple[str, Metrics]], markdown: bool = True,
                 tie_rel: float = 0.0) -> str:
    """A table, one row per run; the best value of each column marked with '*' (values within
    ``tie_rel`` of the best are marked too: a tie), runs outside the fit box marked '†'."""
    best = {}
    for key, _label, sense in COLUMNS:
        vals = [getattr(m, key) for _, m in rows]
        finite = [v for v in vals if math.isfinite(v)]
        best[key] = (min(finite) if sense == 'min' else max(finite)) if finite else None
    header = ['run'] + [label for _, label, _ in COLUMNS]
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for name, m in rows:
        cells = [name + (' †' if not m.valid else '')]
        for key, _label, _sense in COLUMNS:
            v = getattr(m, key)
            b = best[key]
            near = b is not None and math.isfinite(v) and abs(v - b) <= tie_rel * abs(b)
            mark = '*' if len(rows) > 1 and b is not None and (v == b or near) else ''
            cells.append(f'{v:.4g}{mark}')
        lines.append('| ' + ' | '.join(cells) + ' |')
    if any(not m.valid for _, m in rows):
        lines.append('')
        lines.append('† outside the winged-cone fits\' validity box (α ∈ [−3°, 8°], Mach 12-17, '
                     'h 28-42 km): ' + '; '.join(f'{name}: {", ".join(m.outside_fit_box)}'
                                                for name, m in rows if not m.valid))
    if not markdown:
        return '\n'.join(line.replace('|---', '----') for line in lines)
    return '\n'.join(lines)
