"""A user's law from outside the repository in every engine: examples/pd_law installed with
``pip install --no-deps --no-build-isolation --target DIR`` into a temporary directory, found
through its ``hsv.laws`` entry point with DIR on PYTHONPATH (no file of the project changes),
then run through the scripts: the node graph (run.sh) and the offline runner (simulate.sh)
give the same bag byte for byte, compare and inspect read its bags, and a campaign flies it
beside backstepping on the same draws, with the worst-case search and ``--rerun K`` (offline
and through the graph) equal to the campaign row, and the tuner (scripts/tune.sh) lowers its
objective over its declared gains. The conformance helper
(hsv_testing.laws.check_law) passes on pd_example and on the shipped laws."""
from __future__ import annotations

import csv
import importlib
import json
import subprocess
import sys
import time

import pytest
import yaml
from _own_law import EXAMPLE, REPO, error_lines, pip_install_target, script, with_pythonpath
from test_node_graph import MAX_ERR_DEG, RUN_TIMEOUT_S, assert_bags_equal

from hsv_bag.runbag import load_run
from hsv_bringup import rosenv
from hsv_bringup.results import metrics_of
from hsv_bringup.supervisor import Supervisor
from hsv_msgs_py import topics as T
from hsv_testing.laws import check_law

pytestmark = pytest.mark.ros

LAW = 'pd_example'
DESCRIBED = 'pd_example ((kp e + kd e_dot - f_hat) / b0, kp 60 1/s^2, kd 14 1/s)'
RUN_ARGS = ['--controller', LAW, '--scenario', 'disturbed', '--duration', '4',
            '--set', 'controller.pd_example.kd_ps=14']
SAMPLES = 401
INTERNALS = ('hsv/controller/internals: e_rad [rad], e_dot_radps [rad/s], f_hat_radps2 '
             '[rad/s^2], b0_radps2 [1/s^2], fin_unsat_rad [rad]')
CAMPAIGN = ['--controller', f'backstepping,{LAW}', '--runs', '6', '--seed', '3',
            '--set', 'duration_s=4', '--worst-case', '--generations', '2', '--no-figures',
            '--quiet']
RERUN = 2


@pytest.fixture(scope='module')
def pd_site(tmp_path_factory):
    """examples/pd_law installed outside the repo; on this process's sys.path too (the
    conformance helper loads the law here), removed again afterwards."""
    site = pip_install_target(EXAMPLE, tmp_path_factory.mktemp('pd_law') / 'site')
    sys.path.insert(0, str(site))
    importlib.invalidate_caches()
    try:
        yield site
    finally:
        sys.path.remove(str(site))


@pytest.fixture(scope='module')
def env(pd_site):
    """The scripts' environment: loopback ROS on a domain of this module's, the law's DIR on
    PYTHONPATH."""
    domain = rosenv.allocate_domain_id()
    try:
        yield with_pythonpath(rosenv.ros_environment(domain), pd_site)
    finally:
        rosenv.release_domain_id(domain)


def _ok(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert 'Traceback' not in proc.stderr, proc.stderr[-3000:]
    return proc.stdout + proc.stderr


def _registered(env: dict) -> tuple[list[str], bool]:
    code = ('import importlib.metadata as m, json; from hsv_controller.registry import '
            'law_names\ntry:\n    m.distribution("pd-law"); d = True\nexcept '
            'm.PackageNotFoundError:\n    d = False\nprint(json.dumps([list(law_names()), d]))')
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    names, dist = json.loads(proc.stdout)
    return names, dist


def test_the_entry_point_registers_the_law_from_outside(pd_site, env):
    (dist,) = pd_site.glob('pd_law-*.dist-info')
    assert '[hsv.laws]\npd_example = pd_law:LAW' in (dist / 'entry_points.txt').read_text()
    names, installed = _registered(env)
    assert installed and names[:3] == ['backstepping', 'adrc', 'sliding_mode']
    assert LAW in names
    bare = {k: v for k, v in env.items() if k != 'PYTHONPATH'}
    names, installed = _registered(bare)
    assert not installed, ("examples/pd_law is installed in the project's venv: it is the "
                           "user's package, from outside (pip uninstall pd-law)")
    assert LAW not in names


def _wait_exit(proc, timeout_s: float) -> int:
    deadline = time.monotonic() + timeout_s
    while proc.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.returncode is not None, f'{proc.name} still running after {timeout_s:g} s'
    return proc.returncode


def test_graph_bag_equals_offline_bag_and_the_tools_read_them(ros_launch, pd_site, env,
                                                              tmp_path):
    graph_dir, offline_dir = tmp_path / 'graph', tmp_path / 'offline'
    run = ros_launch.start('run', [str(REPO / 'scripts' / 'run.sh'), *RUN_ARGS,
                                   '--out', str(graph_dir), '--domain-id',
                                   str(ros_launch.domain_id)],
                           env={'PYTHONPATH': env['PYTHONPATH']})
    assert _wait_exit(run, RUN_TIMEOUT_S) == 0, run.tail()
    ros_launch.shutdown()
    assert DESCRIBED in run.output()
    out = _ok(script('simulate', *RUN_ARGS, '--out', str(offline_dir), env=env))
    assert DESCRIBED in out
    assert_bags_equal(graph_dir / 'bag', offline_dir / 'bag')
    data = load_run(offline_dir / 'bag')
    assert all(data.counts[t.name] == SAMPLES for t in T.LOOP)
    assert tuple(data.internals) == ('e_rad', 'e_dot_radps', 'f_hat_radps2', 'b0_radps2',
                                     'fin_unsat_rad')
    assert metrics_of(data).max_err_deg < MAX_ERR_DEG
    info = yaml.safe_load(data.custom_data['hsv.run'])
    assert info['controller'] == LAW and info['law'] == DESCRIBED
    # inspect: the internals with their units, the law's parameters as the node had them
    text = _ok(script('inspect', str(graph_dir), env=env))
    assert INTERNALS in text
    assert 'pd_example.kd_ps: 14.0' in text and 'pd_example.kp_ps2: 60.0' in text
    # compare: graph and offline rows equal, beside a backstepping run on the same scenario
    _ok(script('simulate', '--controller', 'backstepping', '--scenario', 'disturbed',
               '--duration', '4', '--out', str(tmp_path / 'bs'), env=env))
    _ok(script('compare', str(graph_dir), str(offline_dir), str(tmp_path / 'bs'), '--out',
               str(tmp_path / 'cmp'), env=env))
    rows = {r['label']: r for r in json.loads((tmp_path / 'cmp' / 'metrics.json').read_text())
            ['runs']}
    graph_row, offline_row = (rows[f'disturbed/{LAW}/{s}'] for s in ('node graph', 'offline'))
    assert graph_row['metrics'] == offline_row['metrics']
    assert graph_row['run_info']['internals'] == dict(pd_law_internals())
    assert 'disturbed/backstepping/offline' in rows
    table = (tmp_path / 'cmp' / 'metrics.md').read_text()
    assert f'| disturbed/{LAW}/node graph | e_dot_radps | rad/s |' in table


def pd_law_internals():
    import pd_law
    return pd_law.INTERNALS


def _rows(campaign_dir):
    with open(campaign_dir / 'runs.csv', newline='') as f:
        return list(csv.DictReader(f))


def test_campaign_beside_backstepping_with_worst_case_and_reruns(pd_site, env, tmp_path):
    out = tmp_path / 'campaign'
    _ok(script('campaign', *CAMPAIGN, '--out', str(out), env=env))
    rows = _rows(out)
    assert len(rows) == 12 and {r['controller'] for r in rows} == {'backstepping', LAW}
    draws = {}
    for r in rows:                     # the same draws for both laws
        draws.setdefault(r['run'], set()).add((r['plant.mass_scale'], r['plant.inertia_scale'],
                                               r['plant.disturbance_phase_rad']))
    assert all(len(d) == 1 for d in draws.values())
    assert all(r['failed'] == '0' for r in rows if r['controller'] == LAW), rows
    summary = (out / 'summary.md').read_text()
    assert f'Paired comparison: backstepping against {LAW} (same draws)' in summary
    worst = load_run(out / 'worst-case' / LAW / 'bag')
    assert yaml.safe_load(worst.custom_data['hsv.run'])['controller'] == LAW
    # --rerun K: full run directories whose metrics equal the campaign rows, offline and
    # through the node graph, and the two bags equal byte for byte
    for extra, suffix in (([], ''), (['--graph'], '-graph')):
        text = _ok(script('campaign', '--out', str(out), '--rerun', str(RERUN), *extra,
                          env=env))
        assert (f'run {RERUN} {LAW}: {out}/reruns/{RERUN}-{LAW}{suffix}: metrics equal the '
                'campaign row exactly') in text, text
    reruns = out / 'reruns'
    assert_bags_equal(reruns / f'{RERUN}-{LAW}' / 'bag', reruns / f'{RERUN}-{LAW}-graph' / 'bag')
    _ok(script('compare', str(reruns / f'{RERUN}-{LAW}'), str(reruns / f'{RERUN}-backstepping'),
               '--out', str(tmp_path / 'cmp'), env=env))
    assert LAW in (tmp_path / 'cmp' / 'metrics.md').read_text()


def test_the_tuner_tunes_pd_example_and_its_values_fly(env, tmp_path):
    result = tmp_path / 'tuned.yaml'
    _ok(script('tune', '--law', LAW, '--params', 'kp_ps2,kd_ps', '--bounds', '10:300,2:40',
               '--set', 'duration_s=10', '--draws', '3', '--maxiter', '2', '--popsize', '3',
               '--out', str(result), env=env))
    tuned = yaml.safe_load(result.read_text())
    assert tuned['law'] == LAW
    assert sorted(tuned['tuned']) == ['controller.pd_example.kd_ps',
                                      'controller.pd_example.kp_ps2']
    assert tuned['objective']['tuned']['objective'] < tuned['objective']['start']['objective']
    sets = [a for k, v in tuned['tuned'].items() for a in ('--set', f'{k}={v!r}')]
    out = _ok(script('simulate', '--controller', LAW, '--scenario', 'disturbed', '--duration',
                     '10', *sets, '--out', str(tmp_path / 'run'), env=env))
    kp = tuned['tuned']['controller.pd_example.kp_ps2']
    assert f'kp {kp:g} 1/s^2' in out


def test_conformance_helper_passes_on_pd_example(pd_site):
    import pd_law
    result = check_law(LAW, Supervisor)
    assert (result.name, result.spec) == (LAW, LAW)
    # kp, kd: inf, below, above their ranges; the boolean: a non-boolean
    assert result.bad_values == 7 and result.cases >= 8
    assert check_law(pd_law.LAW, Supervisor) == result       # the object, by its name
    assert check_law('pd_law:LAW', Supervisor).node_fin_cmd_rad == result.node_fin_cmd_rad


@pytest.mark.parametrize('law', ['backstepping', 'adrc', 'sliding_mode'])
def test_conformance_helper_passes_on_the_shipped_laws(law):
    result = check_law(law, Supervisor)
    assert result.name == law and result.bad_values > 0


def test_a_bad_pd_example_parameter_is_one_line(env, tmp_path):
    proc = script('simulate', *RUN_ARGS, '--set', 'controller.pd_example.kp_ps2=-1', '--out',
                  str(tmp_path / 'x'), env=env)
    assert proc.returncode == 2
    assert error_lines(proc.stderr) == [
        'hsv-simulate: error: scenario disturbed: controller.pd_example.kp_ps2 = -1.0 is out '
        'of range: allowed (0, 10000] 1/s^2']
    assert not (tmp_path / 'x').exists()
