"""Tracking and control metrics of a run, computed from a run bag (one code path for all runs).

Sums on the sample grid (rectangle rule, dt = T) over the whole run:

=================  ===========================================  ==========
metric             definition                                   unit
=================  ===========================================  ==========
rms_err_deg        sqrt(mean(e²)), e = φ_r − φ (true pitch)     deg
max_err_deg        max |e|                                      deg
iae_deg_s          Σ |e| T                                      deg·s
ise_deg2_s         Σ e² T                                       deg²·s
itae_deg_s2        Σ t |e| T                                    deg·s²
energy_deg2_s      Σ δ² T, δ = applied fin                      deg²·s
fin_tv_deg         Σ |δ_k − δ_k−1| (total variation, chatter)   deg
sat_duty           fraction of samples with |δ| at the limit    1
fhat_err_rms       RMS of f̂ − f (ESO against the true f)       rad/s²
=================  ===========================================  ==========
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hsv_bringup.bag import RunData

SAT_REL_TOL = 1e-9  # |δ| within this relative distance of the limit counts as saturated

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


@dataclass(frozen=True)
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

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


def compute_metrics(run: RunData, fin_limit_rad: float, t_end_s: float | None = None
                    ) -> Metrics:
    """Metrics over the samples with t <= t_end_s (all by default)."""
    t = run.t_s
    keep = np.ones_like(t, dtype=bool) if t_end_s is None else t <= t_end_s + 1e-12
    dt = run.counts['sample_time_ns'] * 1e-9
    e_deg = np.degrees(run.reference['phi_r_rad'] - run.true_state['pitch_rad'])[keep]
    fin_deg = np.degrees(run.true_state['fin_applied_rad'])[keep]
    fin = run.true_state['fin_applied_rad'][keep]
    f_err = (run.estimate['f_hat_radps2'] - run.true_state['lumped_disturbance_radps2'])[keep]
    tk = t[keep]
    return Metrics(
        rms_err_deg=float(np.sqrt(np.mean(e_deg ** 2))),
        max_err_deg=float(np.max(np.abs(e_deg))),
        iae_deg_s=float(np.sum(np.abs(e_deg)) * dt),
        ise_deg2_s=float(np.sum(e_deg ** 2) * dt),
        itae_deg_s2=float(np.sum(tk * np.abs(e_deg)) * dt),
        energy_deg2_s=float(np.sum(fin_deg ** 2) * dt),
        fin_tv_deg=float(np.sum(np.abs(np.diff(fin_deg)))),
        sat_duty=float(np.mean(np.abs(fin) >= fin_limit_rad * (1 - SAT_REL_TOL))),
        fhat_err_rms=float(np.sqrt(np.mean(f_err ** 2))),
        duration_s=float(tk[-1] - tk[0]),
        samples=int(keep.sum()),
    )


def format_table(rows: list[tuple[str, Metrics]], markdown: bool = True) -> str:
    """A table, one row per run; the best value of each column marked with '*'."""
    best = {}
    for key, _label, sense in COLUMNS:
        vals = [getattr(m, key) for _, m in rows]
        finite = [v for v in vals if math.isfinite(v)]
        best[key] = (min(finite) if sense == 'min' else max(finite)) if finite else None
    header = ['run'] + [label for _, label, _ in COLUMNS]
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for name, m in rows:
        cells = [name]
        for key, _label, _sense in COLUMNS:
            v = getattr(m, key)
            mark = '*' if len(rows) > 1 and best[key] is not None and v == best[key] else ''
            cells.append(f'{v:.4g}{mark}')
        lines.append('| ' + ' | '.join(cells) + ' |')
    if not markdown:
        return '\n'.join(line.replace('|---', '----') for line in lines)
    return '\n'.join(lines)
