"""scripts/reproduce.sh end to end on shortened runs: report, tables and figures are produced."""
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.ros
def test_reproduce_writes_report_and_figures(tmp_path):
    out, runs = tmp_path / 'docs', tmp_path / 'runs'
    proc = subprocess.run([sys.executable, '-m', 'hsv_studies.reproduce', '--duration', '2',
                           '--campaign-runs', '6', '--generations', '1', '--out-dir', str(out),
                           '--runs-dir', str(runs)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = (out / 'results.md').read_text()
    for heading in ('## Robustness: 6 paired draws', '### Worst case found by differential',
                    '## Set 1: nominal', '## Set 2: disturbance and uncertainty',
                    'paper-literal amplitude', '## The four ±20 % mass and inertia corners',
                    '## What the adaptation did', "## Does the paper's claim hold on this "
                    'vehicle?'):
        assert heading in report, heading
    # every figure the report links exists and is a PNG
    links = re.findall(r'\]\((figures/[^)]+\.png)\)', report)
    assert len(links) == 3 * 7 + 3           # 7 figures per set (internals too), campaign
    for rel in links:
        assert (out / rel).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', rel
    data = json.loads((out / 'results.json').read_text())
    assert set(data['sets']) == {'nominal', 'disturbed', 'paper_literal'}
    laws = list(data['campaign']['controllers'])
    assert laws == ['backstepping', 'adrc', 'sliding_mode']      # the shipped laws
    assert len(data['dispersion']) == 4 * len(laws)              # 4 corners x laws
    assert set(data['sets']['nominal']) == set(laws) == set(data['laws'])
    assert data['campaign']['runs'] == 6
    # the numbers in the report are the computed ones
    rms = data['sets']['nominal']['backstepping']['rms_err_deg']
    assert f'{rms:.4g}' in report
    p95 = data['campaign']['controllers']['adrc']['metrics']['max_err_deg']['p95']
    assert f'ADRC {p95:.4g} deg' in report


def test_readme_results_are_the_committed_reports_numbers():
    """The README's result blocks are made from docs/results.json (reproduce.sh --readme)."""
    from hsv_studies.reproduce_report import readme_blocks
    data = json.loads((REPO / 'docs' / 'results.json').read_text())
    readme = (REPO / 'README.md').read_text()
    for name, body in readme_blocks(data).items():
        assert f'<!-- {name}:start -->\n{body}\n<!-- {name}:end -->' in readme, name
