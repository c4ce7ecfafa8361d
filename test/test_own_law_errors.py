"""A user's law that cannot be used, through the scripts: an unknown name, an entry point that
fails to import (a broken package installed outside the repo), a kernel that does not compile,
one compiled for another signature, one returning a tuple, a parameter out of range (of an
installed law and of a module.path:NAME law). Each is
one line naming the law and what is wrong, exit code 2, and nothing written (no run or
campaign directory). A law returning NaN at run time stops the run at that sample with the
reason, and the bag is kept, readable."""
from __future__ import annotations

import pytest
from _own_law import (
    BROKEN_PACKAGE,
    EXAMPLE,
    error_lines,
    pip_install_target,
    script,
    with_pythonpath,
    write_files,
    write_law_modules,
)

from hsv_bag.runbag import load_run
from hsv_bringup import rosenv
from hsv_msgs_py import topics as T
from hsv_msgs_py.status import EXIT_CONFIG

SIGNATURE = '(Array(float64, 1, \'C\', False, aligned=True), Array(float64, 1, \'C\', False, ' \
            'aligned=True), LawInputs(float64 x 11), Array(float64, 1, \'C\', False, ' \
            'aligned=True)) -> float64'
# --controller, extra arguments, what the one error line says after "<prog>: error: "
CASES = {
    'unknown name': ('no_such_law', [], "law 'no_such_law' is not registered: allowed "
                     'backstepping, adrc, sliding_mode, '),
    'entry point fails to import': (
        'broken_example', [], 'law broken_example: importing broken_law failed: '
        "ModuleNotFoundError: No module named 'a_missing_dependency'"),
    'kernel does not compile': (
        'bad_compile:LAW', [], 'law bad_compile: step kernel does not compile as step(params, '
        "state, inputs: LawInputs, internals) -> float: Unknown attribute 'no_such_input'"),
    'wrong signature': (
        'bad_signature:LAW', [], 'law bad_signature: step kernel is compiled for (float64, '
        f'float64), not the interface signature {SIGNATURE}'),
    'wrong return shape': (
        'bad_return:LAW', [], 'law bad_return: step kernel does not compile as step(params, '
        'state, inputs: LawInputs, internals) -> float: '),
    'parameter out of range': (
        'pd_example', ['--set', 'controller.pd_example.kp_ps2=-1'],
        'scenario disturbed: controller.pd_example.kp_ps2 = -1.0 is out of range: allowed '
        '(0, 10000] 1/s^2'),
    # a module.path:NAME law's section is known once --controller names it
    'parameter out of range, module law': (
        'nan_law:LAW', ['--set', 'controller.nan_law.gain_ps2=-1'],
        'scenario disturbed: controller.nan_law.gain_ps2 = -1.0 is out of range: allowed '
        '[0, 100] 1/s^2'),
}
# script -> (its program name, how it names the controller(s), its own arguments)
SCRIPTS = {
    'run': ('hsv-run', lambda c: [c], ['--scenario', 'disturbed', '--duration', '2']),
    'simulate': ('hsv-simulate', lambda c: [c], ['--scenario', 'disturbed', '--duration', '2']),
    'campaign': ('hsv-campaign', lambda c: [f'backstepping,{c}'], ['--runs', '4']),
}


@pytest.fixture(scope='module')
def env(tmp_path_factory):
    """pd_example and the broken package installed outside the repo, the broken laws' modules,
    all on PYTHONPATH; loopback ROS on a domain of this module's (no case gets that far)."""
    root = tmp_path_factory.mktemp('laws')
    site = pip_install_target(EXAMPLE, root / 'site')
    pip_install_target(write_files(root / 'broken_law', BROKEN_PACKAGE), site)
    modules = write_law_modules(root / 'modules')
    domain = rosenv.allocate_domain_id()
    try:
        yield with_pythonpath(rosenv.ros_environment(domain), site, modules)
    finally:
        rosenv.release_domain_id(domain)


@pytest.mark.parametrize('name', SCRIPTS)
@pytest.mark.parametrize('case', CASES)
def test_a_law_that_cannot_be_used_is_one_line_and_nothing_is_written(env, tmp_path, name,
                                                                      case):
    controller, extra, expected = CASES[case]
    prog, names, args = SCRIPTS[name]
    out = tmp_path / 'out'
    proc = script(name, '--controller', *names(controller), *args, *extra, '--out', str(out),
                  env=env)
    assert proc.returncode == EXIT_CONFIG, proc.stdout[-2000:] + proc.stderr[-2000:]
    errors = error_lines(proc.stderr)
    assert len(errors) == 1 and errors[0].startswith(f'{prog}: error: '), proc.stderr
    assert expected in errors[0], errors[0]
    assert 'Traceback' not in proc.stderr
    assert not out.exists(), sorted(p.name for p in out.iterdir())


def test_a_law_returning_nan_stops_the_offline_run_and_keeps_the_bag(env, tmp_path):
    proc = script('simulate', '--controller', 'nan_law:LAW', '--scenario', 'nominal',
                  '--duration', '2', '--out', str(tmp_path / 'run'), env=env)
    assert proc.returncode == 1, proc.stderr
    (line,) = error_lines(proc.stderr)
    assert line.startswith('hsv-simulate: error: the loop stopped after t = 1.22 s: law '
                           'nan_law returned a non-finite fin command at t = 1.23 s'), line
    assert 'Traceback' not in proc.stderr
    run = load_run(tmp_path / 'run' / 'bag')          # closed and readable, up to t = 1.22 s
    assert run.counts[T.FIN_CMD.name] == 123 and run.t_s[-1] == pytest.approx(1.22)
    assert tuple(run.internals) == ('t_s',)


@pytest.mark.ros
def test_a_law_returning_nan_stops_the_graph_run_and_keeps_the_bag(env, tmp_path):
    run_dir = tmp_path / 'run'
    proc = script('run', '--controller', 'nan_law:LAW', '--scenario', 'nominal', '--duration',
                  '2', '--out', str(run_dir), '--domain-id', env['ROS_DOMAIN_ID'], env=env)
    assert proc.returncode == 1, proc.stderr
    errors = error_lines(proc.stderr)
    assert errors == ['hsv-run: error: controller node exited with code 3: law nan_law returned '
                      'fin_cmd_rad = nan at t = 1.23 s (sample 123)'], proc.stderr
    assert 'Traceback' not in proc.stderr
    run = load_run(run_dir / 'bag')
    assert run.counts[T.FIN_CMD.name] == 123          # commands of samples 0 .. 122
