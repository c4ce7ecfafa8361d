"""Any law's internals, with the units it declares, in compare (metrics.md, metrics.json,
internals.png) and inspect (the summary's Internals line, --echo): the third shipped law and a
user's law given as ``module.path:NAME`` (``campaign_laws``, beside this file)."""
from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import pytest

from hsv_bag.inspect import format_info, open_any
from hsv_bag.messages import echo
from hsv_bag.runbag import RUN_KEY, load_run
from hsv_bringup.offline import simulate
from hsv_bringup.results import run_info_of
from hsv_bringup.scenario import load_scenario
from hsv_controller.registry import get_law
from hsv_studies.compare import compare_runs
from hsv_studies.internals import UNKNOWN_UNIT, units_of

HERE = Path(__file__).resolve().parent
PID = 'campaign_laws:PID'
LAWS = ('sliding_mode', PID, 'backstepping')


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('internals')
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(HERE))
        out = {}
        for c in LAWS:
            bag = root / c.replace(':', '_') / 'bag'
            simulate(load_scenario('nominal', ['duration_s=2.0']), c, bag)
            out[c] = bag
        yield out


def test_compare_lists_each_laws_internals_with_their_units(bags, tmp_path):
    result = compare_runs([bags[c] for c in LAWS], tmp_path, warn=None)
    data = json.loads((tmp_path / 'metrics.json').read_text())
    md = (tmp_path / 'metrics.md').read_text()
    for c in LAWS:
        label = f'nominal/{c}/offline'
        law = get_law(c)
        assert [(r['name'], r['unit']) for r in data['internals'][label]] == list(law.internals)
        run = load_run(bags[c])
        for r in data['internals'][label]:
            values = run.internals[r['name']]
            assert (r['min'], r['max'], r['final']) == (
                float(values.min()), float(values.max()), float(values[-1]))
            assert f"| {label} | {r['name']} | {r['unit']} |" in md
    assert '| nominal/campaign_laws:PID/offline | e_int | rad s |' in md
    png = Path(result['figures']['internals'])
    assert png == tmp_path / 'internals.png' and png.read_bytes()[:4] == b'\x89PNG'


def test_inspect_shows_the_internals_units(bags):
    text = format_info(open_any(bags[PID], check=True))
    assert ('Internals:         hsv/controller/internals: e [rad], e_dot [rad/s], '
            'e_int [rad s], fin [rad]') in text
    out = io.StringIO()
    assert echo(open_any(bags['sliding_mode']), '/hsv/controller/internals', 1, out) == 1
    lines = out.getvalue().splitlines()
    names = [line.split()[1] for line in lines if line.startswith('#   ')]
    units = [line.rsplit('[', 1)[1].rstrip(']') for line in lines if line.startswith('#   ')]
    assert list(zip(names, units)) == list(get_law('sliding_mode').internals)


def test_a_bag_without_recorded_units_takes_them_from_a_known_law(bags):
    run = load_run(bags['sliding_mode'])
    info = run_info_of(run)
    assert info['internals'] == dict(get_law('sliding_mode').internals)
    import yaml
    old = {k: v for k, v in info.items() if k != 'internals'}
    bare = dataclasses.replace(run, custom_data={**run.custom_data,
                                                 RUN_KEY: yaml.safe_dump(old)})
    assert units_of(bare, old) == dict(get_law('sliding_mode').internals)
    unknown = {**old, 'controller': 'not_a_law_here'}
    assert set(units_of(bare, unknown).values()) == {UNKNOWN_UNIT}
