"""Run directories and the results printed at the end of every run (offline or node graph)."""
from __future__ import annotations

import datetime
import json
from pathlib import Path

import yaml

from hsv_bringup.bag import RUN_KEY, BagError, RunData, load_run
from hsv_bringup.metrics import Metrics, compute_metrics, format_table

PAPER_DISTURBANCE_NM = 2e3   # the paper's M_gz amplitude


def new_run_dir(out: str | None, scenario: str, controller: str, source: str) -> Path:
    """``out`` (must not hold a bag yet) or ``runs/<time>_<scenario>_<controller>_<source>``."""
    if out is None:
        stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S-%f')
        path = Path('runs') / f'{stamp}_{scenario}_{controller}_{source}'
    else:
        path = Path(out)
    if (path / 'bag').exists():
        raise BagError(f'{path / "bag"} exists already: choose a new --out directory')
    path.mkdir(parents=True, exist_ok=True)
    return path


def run_info_of(run: RunData) -> dict:
    text = run.custom_data.get(RUN_KEY, '')
    info = yaml.safe_load(text) if text else None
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


def metrics_of(run: RunData) -> Metrics:
    import math
    info = run_info_of(run)
    return compute_metrics(run, math.radians(float(info.get('fin_limit_deg', 30.0))))


def report(run_dir: Path, bag_path: Path) -> str:
    """Metrics of a finished run as text; also writes metrics.json and metrics.md."""
    run = load_run(bag_path)
    info = run_info_of(run)
    m = metrics_of(run)
    head = [f"scenario   {info.get('scenario')}  ({disturbance_note(float(info.get('disturbance_amplitude_nm', 0.0)))}; "
            f"mass x{info.get('mass_scale')}, inertia x{info.get('inertia_scale')})",
            f"controller {info.get('law')}",
            f"source     {info.get('source')}, {m.samples} samples over {m.duration_s:g} s",
            f'bag        {bag_path}']
    table = format_table([(label(run), m)])
    (run_dir / 'metrics.json').write_text(json.dumps({'run': info, 'metrics': m.as_dict()},
                                                     indent=2) + '\n')
    (run_dir / 'metrics.md').write_text('\n'.join(head) + '\n\n' + table + '\n')
    return '\n'.join(head) + '\n\n' + table
