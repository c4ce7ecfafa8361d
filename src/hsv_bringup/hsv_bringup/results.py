"""Run directories and the results printed at the end of every run (offline or node graph).

A run directory holds ``bag/``, ``scenario.yaml``, ``metrics.json`` and ``metrics.md`` (and, for
node-graph runs, ``params.yaml`` and ``logs/``). It is always new: an existing directory that
holds anything is refused, so no user file is ever overwritten.
"""
from __future__ import annotations

import datetime
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hsv_bag.runbag import RUN_KEY, RunData
from hsv_bringup.metrics import Metrics, compute_metrics, format_table

PAPER_DISTURBANCE_NM = 2e3   # the paper's M_gz amplitude


class RunDirError(ValueError):
    """The run directory cannot be used (one line)."""


def run_dir_path(out: str | None, scenario: str, controller: str, source: str) -> Path:
    """``out``, or ``runs/<time>_<scenario>_<controller>_<source>`` (not created)."""
    if out is not None:
        return Path(out)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S-%f')
    return Path('runs') / f'{stamp}_{scenario}_{controller}_{source}'


def create_run_dir(path: Path) -> Path:
    """Create ``path`` (new, or an empty directory). Raises :class:`RunDirError` for a
    directory that holds files or cannot be made."""
    if path.exists():
        if not path.is_dir():
            raise RunDirError(f'--out {path} is a file: give a new directory')
        if any(path.iterdir()):
            raise RunDirError(f'--out {path} exists and is not empty: give a new directory '
                              '(nothing is overwritten)')
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / '.hsv-write-test'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        raise RunDirError(f'cannot create --out {path}: {exc.strerror}') from None
    return path


def prepare_run_dir(out: str | None, scenario: str, controller: str, source: str) -> Path:
    """:func:`run_dir_path`, created (:func:`create_run_dir`)."""
    return create_run_dir(run_dir_path(out, scenario, controller, source))


def write_run_files(run_dir: Path, scenario: Any) -> None:
    """``scenario.yaml`` of the run (the fully resolved scenario)."""
    (run_dir / 'scenario.yaml').write_text(scenario.to_yaml())


def run_info_of(run: RunData) -> dict:
    text = run.custom_data.get(RUN_KEY, '')
    try:
        info = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        info = None
    return info if isinstance(info, dict) else {}


def label(run: RunData) -> str:
    info = run_info_of(run)
    return f"{info.get('scenario', '?')}/{info.get('controller', '?')}/{info.get('source', '?')}"


def disturbance_note(amplitude_nm: float) -> str:
    if amplitude_nm == 0:
        return 'no disturbance moment'
    kind = ('paper-literal' if amplitude_nm == PAPER_DISTURBANCE_NM else
            'scaled to this vehicle' if amplitude_nm > PAPER_DISTURBANCE_NM else 'custom')
    return f'M_gz amplitude {amplitude_nm:.3g} N m ({kind}; the paper uses 2e3 N m)'


class MissingTopics(ValueError):
    """A run lacks a topic a result needs (one line naming it)."""


def metrics_of(run: RunData) -> Metrics:
    """The metrics of a recorded run (the same kernel the loop accumulates them with)."""
    from hsv_msgs_py import topics as T

    missing = run.missing(T.TRUE_STATE, T.REFERENCE, T.ESTIMATE)
    if missing:
        raise MissingTopics(f'cannot compute the metrics of {run.path or "the run"}: the bag has '
                            f'no {", ".join(missing)} (recorded with --record-exclude?)')
    info = run_info_of(run)
    dt = T.seconds(run.counts['sample_time_ns'])
    return compute_metrics(run.t_s, run.reference['phi_r_rad'], run.true_state, run.estimate,
                           math.radians(float(info.get('fin_limit_deg', 30.0))), dt)


def write_record(run_dir: Path, info: dict, metrics: dict | None,
                 timing: dict | None = None) -> None:
    """``metrics.json``: the run's description, its metrics (None: the bag lacks the topics
    they need) and, for a node-graph run, its ``timing``
    (:meth:`hsv_bringup.graph.GraphRun.timing`)."""
    record = {'run': info, 'metrics': metrics} | ({'timing': timing} if timing else {})
    (run_dir / 'metrics.json').write_text(json.dumps(record, indent=2, allow_nan=True) + '\n')


def hand_over_lines(run: RunData, info: dict) -> list[str]:
    """One line per hand-over of the run record (``switch``): the law taking over and the fin
    command's jump across the sample boundary, δ(t_k) − δ(t_k−1), beside the largest
    sample-to-sample change of the run outside the hand-overs (what a bumpless hand-over
    stays within)."""
    events = info.get('switch') or []
    fin = np.asarray(run.fin_cmd_rad)
    if not events or len(fin) < 2:
        return []
    steps = np.abs(np.diff(fin))
    ks = [int(e['sample']) for e in events if 0 < int(e['sample']) < len(fin)]
    normal = np.delete(steps, [k - 1 for k in ks]) if ks else steps
    typical = float(np.degrees(normal.max())) if normal.size else math.nan
    out = []
    for e in events:
        k = int(e['sample'])
        if not 0 < k < len(fin):
            continue
        jump = math.degrees(fin[k] - fin[k - 1])
        out.append(f"hand-over  t = {float(e['at_s']):g} s (sample {k}) to {e['to']}: fin jump "
                   f'{jump:+.4f} deg (largest other step of the run {typical:.4f} deg)')
    return out


def report(run_dir: Path, run: RunData, info: dict, m: Metrics, bag_path: Path,
           timing: dict | None = None) -> str:
    """Metrics of a finished run as text; also writes metrics.json (:func:`write_record`)
    and metrics.md."""
    head = [f"scenario   {info.get('scenario')}  "
            f"({disturbance_note(float(info.get('disturbance_amplitude_nm', 0.0)))}; "
            f"mass x{info.get('mass_scale')}, inertia x{info.get('inertia_scale')})",
            f"controller {info.get('law')}",
            f"source     {info.get('source')}, {m.samples} samples over {m.duration_s:g} s",
            f'bag        {bag_path}']
    for line in hand_over_lines(run, info):
        head.append(line)
    if m.outside_fit_box:
        head.append('validity   OUTSIDE the winged-cone fit box: '
                    + '; '.join(m.outside_fit_box) + ' (the model is not trusted there)')
    table = format_table([(f"{info.get('scenario', '?')}/{info.get('controller', '?')}/"
                           f"{info.get('source', '?')}", m)])
    write_record(run_dir, info, m.as_dict(), timing)
    (run_dir / 'metrics.md').write_text('\n'.join(head) + '\n\n' + table + '\n')
    return '\n'.join(head) + '\n\n' + table
