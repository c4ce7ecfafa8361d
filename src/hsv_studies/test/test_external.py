"""The campaign's side of ``--external`` without ROS: the NAME=COMMAND values and their checks,
the rows made from the run directories (complete, failed, invalid draw), their place in the
table and the statistics, and the options repeated by the resume command."""
import argparse
import json
import math

import pytest

from hsv_msgs_py.config import ConfigError
from hsv_studies import campaign_plan, external, summary, table
from hsv_studies.chunks import STATUS_CONFIG
from hsv_studies.external import STATUS_EXTERNAL_FAILED, External

SHORT = ['duration_s=1.0']
METRICS = {'rms_err_deg': 0.1, 'max_err_deg': 0.2, 'iae_deg_s': 0.3, 'ise_deg2_s': 0.4,
           'itae_deg_s2': 0.5, 'energy_deg2_s': 0.6, 'fin_tv_deg': 0.7, 'sat_duty': 0.0,
           'fhat_err_rms': 0.8, 'duration_s': 1.0, 'samples': 101, 'outside_fit_box': [],
           'failed': False}


def test_parse_external_splits_at_the_first_equals_sign():
    assert external.parse_external(" pd = python n.py --gain=3 ") == \
        External('pd', 'python n.py --gain=3')


@pytest.mark.parametrize('text,said', [
    ('pd', "no '='"), ('=x', "the name '' is not allowed"), ('p/d=x', "the name 'p/d'"),
    ('pd=', 'the command is empty'), ('a.b=x', "the name 'a.b'")])
def test_parse_external_refuses_in_one_line(text, said):
    with pytest.raises(ConfigError) as exc:
        external.parse_external(text)
    assert said in str(exc.value) and '\n' not in str(exc.value)


@pytest.mark.parametrize('name,said', [
    ('adrc', 'clashes with --controller adrc'), ('backstepping', 'the registered law'),
    ('none', '--controller none'), ('sliding_mode', 'the registered law sliding_mode')])
def test_a_name_may_not_be_a_law(name, said):
    with pytest.raises(ConfigError, match=said):
        external.check_names((External(name, 'x'),), ('adrc',))


@pytest.fixture(scope='module')
def plan():
    return campaign_plan.make_plan('disturbed', SHORT, ['adrc'], 3, 'paper', 5)


def _result(out, name, k, **res):
    d = external.run_dir(out, name, k)
    d.mkdir(parents=True)
    (d / external.RESULT_FILE).write_text(json.dumps(res))


def test_rows_of_complete_failed_and_invalid_runs_join_the_laws_rows(plan, tmp_path):
    ext = (External('pd', 'python n.py'),)
    external.save_externals(tmp_path, ext)
    assert external.load_externals(tmp_path) == ext
    _result(tmp_path, 'pd', 0, outcome='complete', metrics=METRICS)
    _result(tmp_path, 'pd', 1, outcome='failed', reason='external node exited with code 1')
    _result(tmp_path, 'pd', 2, outcome='invalid', reason='no trim')
    assert external.missing(plan, ext, tmp_path) == []
    laws = [{'run': k, 'controller': 'adrc', 'x': k} for k in (2, 0, 1)]
    view, rows = external.joined(plan, laws, tmp_path)
    assert [(r['run'], r['controller']) for r in rows] == [
        (0, 'adrc'), (0, 'pd'), (1, 'adrc'), (1, 'pd'), (2, 'adrc'), (2, 'pd')]
    assert view.controllers == ('adrc', 'pd') and view.to_mapping()['external'] == {
        'pd': 'python n.py'}
    pd = {r['run']: r for r in rows if r['controller'] == 'pd'}
    assert pd[0]['status'] == 0 and not pd[0]['failed'] and pd[0]['rms_err_deg'] == 0.1
    assert pd[1]['status'] == STATUS_EXTERNAL_FAILED and pd[1]['failed']
    assert pd[1]['error'] == 'external node exited with code 1'
    assert math.isnan(pd[1]['rms_err_deg'])
    assert pd[2]['status'] == STATUS_CONFIG and pd[2]['error'] == 'no trim'
    draw = plan.parsed.draw(plan.seed, 1)      # the plan's draw: the laws' values
    assert {k: pd[1][k] for k in draw} == draw
    extra = external.summary_extra(tmp_path)['external']['controllers']['pd']
    assert extra['complete'] == 1 and [f['run'] for f in extra['failed']] == [1, 2]
    text = external.markdown({'external': external.summary_extra(tmp_path)['external']})
    assert '| pd | #1 | external node exited with code 1 |' in text


def test_the_statistics_pair_an_external_controller_with_the_laws(plan, tmp_path):
    external.save_externals(tmp_path, (External('pd', 'x'),))
    for k in range(3):
        _result(tmp_path, 'pd', k, outcome='complete', metrics=METRICS)
    rows = [external.row_of(plan, 'pd', k, tmp_path) | {'controller': 'adrc'} for k in range(3)]
    view, every = external.joined(plan, rows, tmp_path)
    cols = table.Columns.of_rows(view.controllers, plan.parsed.keys, every)
    s = summary.summarise(view, cols, external.summary_extra(tmp_path))
    assert list(s['controllers']) == ['adrc', 'pd']
    assert s['paired']['adrc - pd']['rms_err_deg']['ties'] == 1.0
    assert s['plan']['controllers'] == ['adrc', 'pd']


def test_without_external_controllers_nothing_changes(plan, tmp_path):
    rows = [{'run': 0, 'controller': 'adrc'}]
    assert external.joined(plan, rows, tmp_path) == (plan, rows)
    assert external.summary_extra(tmp_path) == {} and external.markdown({}) == ''


def test_the_resume_command_repeats_the_executor_options():
    args = argparse.Namespace(graph_jobs=2, run_timeout=90.0, ready_timeout=None,
                              scheduler=None, worst_case=False, no_figures=True)
    assert campaign_plan.resume_command(campaign_plan.Path('c'), args) == (
        'scripts/campaign.sh --resume --out c --no-figures --graph-jobs 2 --run-timeout 90')
