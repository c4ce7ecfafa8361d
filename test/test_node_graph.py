"""The ROS 2 node graph, launch_testing style: processes on a domain of their own, assertions
while they run, SIGINT → SIGTERM → SIGKILL shutdown, exit codes asserted afterwards.

Verifies: both controllers' graph bags equal the offline runner's bags message for message
(byte for byte); determinism under CPU load; the ``none`` mode with a user's controller that
exits on the end-of-run signal; NaN on the loop; killed and hung nodes tripping the watchdog;
one-line start errors; run.sh's Ctrl-C, results and controller swap.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hsv_bag.rosbag2 import open_bag
from hsv_bag.runbag import load_run
from hsv_bringup.graph import NODE_MODULES, GraphOptions, node_parameters, params_file
from hsv_bringup.offline import simulate
from hsv_bringup.results import metrics_of
from hsv_bringup.scenario import load_scenario
from hsv_msgs_py import topics as T

pytestmark = pytest.mark.ros

DURATION_S = 4.0          # shortened scenario: 401 samples, a few seconds of wall time
SAMPLES = 401
RUN_TIMEOUT_S = 120.0     # wall deadline of one shortened run on a loaded 2-core machine
# Tracking bound over the first 4 s of the disturbed scenario (abrupt reference steps start
# at 20 s, so this covers the start transient of the x̂(0) = 0 observer and the disturbance).
MAX_ERR_DEG = 1.0
WATCHDOG_S = 2.0


def _scenario(name='disturbed', *extra):
    return load_scenario(name, [f'duration_s={DURATION_S}', *extra])


def start_graph(launch, scenario, controller, run_dir, roles=None, watchdog_s=5.0, **opts):
    """Start the node set one process per node, as hsv-run does, from the same params file."""
    run_dir.mkdir(parents=True, exist_ok=True)
    nodes = node_parameters(scenario, controller, run_dir,
                            GraphOptions(watchdog_s=watchdog_s, **opts))
    params = params_file(nodes, run_dir)
    for role in roles or [r for r in T.ROLES if r in nodes]:
        launch.start_module(role, NODE_MODULES[role], '--ros-args', '-r', f'__node:={role}',
                            '--params-file', str(params))
    return run_dir / 'bag'


def raw_messages(bag):
    return list(open_bag(bag).iter_raw())


def assert_bags_equal(a, b):
    """The same messages (topic, stamp, serialized bytes), in the same order."""
    ma, mb = raw_messages(a), raw_messages(b)
    assert len(ma) == len(mb), f'{len(ma)} messages against {len(mb)}'
    diff = [i for i, (x, y) in enumerate(zip(ma, mb)) if x != y]
    assert not diff, f'{len(diff)} messages differ, the first: {ma[diff[0]][:2]}'


@pytest.mark.parametrize('controller', ['backstepping', 'adrc', 'sliding_mode'])
def test_graph_run_equals_offline_run(ros_launch, tmp_path, controller):
    scenario = _scenario()
    bag = start_graph(ros_launch, scenario, controller, tmp_path / 'graph')
    done = ros_launch.processes['recorder'].wait_for_status('complete', RUN_TIMEOUT_S)
    assert done['t_s'] == DURATION_S
    ros_launch.wait_for_output('plant', r'all nodes ready', 5.0)
    ros_launch.shutdown()
    ros_launch.assert_exit_codes()        # every node stops cleanly (0) on SIGINT
    run = load_run(bag)
    assert all(run.counts[t.name] == SAMPLES for t in T.LOOP)
    assert metrics_of(run).max_err_deg < MAX_ERR_DEG
    fields = set(run.internals)
    assert ('gamma_hat' in fields) == (controller == 'backstepping')
    assert ('kp_ps2' in fields) == (controller == 'adrc')
    assert ('surface_radps' in fields) == (controller == 'sliding_mode')
    # The run record names its topics as the bag does (fully qualified).
    recorded = __import__('yaml').safe_load(run.custom_data['hsv.run'])['recorded_topics']
    assert recorded == [T.fully_qualified(t.name) for t in T.RECORDED]
    assert sorted(recorded) == sorted(t for t, _ty in open_bag(bag).topics.values())
    simulate(scenario, controller, tmp_path / 'offline')
    assert_bags_equal(bag, tmp_path / 'offline')


def _cpu_hogs(seconds):
    code = f'import time\nt = time.time() + {seconds}\nwhile time.time() < t: pass'
    return [subprocess.Popen([sys.executable, '-c', code]) for _ in range(os.cpu_count() or 2)]


def test_graph_deterministic_under_cpu_load(tmp_path, new_launcher):
    """Two runs, one of them with every core busy, give identical message data."""
    scenario = _scenario('disturbed', 'plant.pitch_noise_std_deg=0.01', 'plant.noise_seed=3')
    bags = []
    for i, loaded in enumerate((False, True)):
        hogs = _cpu_hogs(RUN_TIMEOUT_S) if loaded else []
        try:
            with new_launcher() as launch:
                try:
                    bags.append(start_graph(launch, scenario, 'backstepping', tmp_path / str(i)))
                    launch.processes['recorder'].wait_for_status('complete', RUN_TIMEOUT_S)
                    launch.shutdown()
                    launch.assert_exit_codes()
                except BaseException:
                    print(f'[domain {launch.domain_id}]\n{launch.report()}')
                    raise
        finally:
            for h in hogs:
                h.kill()
                h.wait()
    assert_bags_equal(bags[0], bags[1])


@pytest.mark.parametrize('given,recorded', [(None, 'my_controller'), ('pd-v2', 'pd-v2')])
def test_none_mode_driven_by_a_user_controller(ros_launch, tmp_path, given, recorded):
    """The run record names the user's controller: --controller-name, else its node name."""
    scenario = _scenario('nominal')
    bag = start_graph(ros_launch, scenario, 'none', tmp_path,
                      **({'controller_name': given} if given else {}))
    time.sleep(1.0)   # the plant must wait for the user's controller, not start without it
    assert 'all nodes ready' not in ros_launch.processes['plant'].output()
    user = ros_launch.start_module('user_controller', '_pd_controller', '--ros-args', '-p',
                                   'use_sim_time:=true')
    ros_launch.processes['recorder'].wait_for_status('complete', RUN_TIMEOUT_S)
    # The user's node exits by itself on the latched end-of-run signal.
    user.wait_for_output(r'run ended: complete', 10.0)
    deadline = time.monotonic() + 10.0
    while user.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert user.returncode == 0
    ros_launch.shutdown()
    ros_launch.assert_exit_codes()
    run = load_run(bag)
    assert run.counts[T.FIN_CMD.name] == SAMPLES and run.counts[T.INTERNALS.name] == 0
    assert metrics_of(run).max_err_deg < MAX_ERR_DEG
    info = __import__('yaml').safe_load(run.custom_data['hsv.run'])
    assert info['controller'] == recorded and info['outcome'] == 'complete'
    assert info['law'] == ('external node /my_controller' if given is None
                           else 'external node pd-v2')


def test_nan_on_a_loop_topic_stops_the_run(ros_launch, tmp_path):
    bag = start_graph(ros_launch, _scenario('nominal'), 'none', tmp_path, watchdog_s=WATCHDOG_S)
    ros_launch.start_module('user_controller', '_pd_controller', '--nan-at-step', '123')
    ros_launch.wait_for_output('plant', r'plant: error: non-finite value on hsv/fin_cmd: '
                               r'position\[elevator\] = nan at t = 1\.230000 s', RUN_TIMEOUT_S)
    line = ros_launch.wait_for_output('recorder', r'recorder: error: watchdog: .*',
                                      RUN_TIMEOUT_S)
    # Every topic reached step 123; the plant is gone: the message says so, blaming nobody else.
    assert 'the plant did not publish step 124' in line.group(0)
    assert 'its publisher is gone' in line.group(0)
    ros_launch.shutdown()
    codes = ros_launch.exit_codes
    assert codes['plant'] == 3 and codes['recorder'] == 4
    run = load_run(bag)   # closed and readable, up to the failing step
    assert run.counts[T.MEASURED.name] == 124


@pytest.mark.parametrize('how', ['crash', 'hang'])
def test_silent_eso_trips_the_watchdog(ros_launch, tmp_path, how):
    bag = start_graph(ros_launch, load_scenario('nominal', ['duration_s=150']), 'backstepping',
                      tmp_path, watchdog_s=WATCHDOG_S)
    ros_launch.processes['recorder'].wait_for_status('progress', RUN_TIMEOUT_S,
                                                     lambda r: r['t_s'] >= 1.0)
    eso = ros_launch.processes['eso']
    eso.signal_group(signal.SIGKILL if how == 'crash' else signal.SIGSTOP)
    t0 = time.monotonic()
    line = ros_launch.wait_for_output(
        'recorder', r'recorder: error: watchdog: .*hsv/eso/estimate \(from eso\) went silent: '
        r'last step (\d+)', WATCHDOG_S + 10.0)
    assert time.monotonic() - t0 < WATCHDOG_S + 5.0
    if how == 'hang':                 # a stopped node still has its publisher: never "gone"
        assert 'publisher is gone' not in line.string
    last_step = int(line.group(1))
    ros_launch.wait_for_output('recorder', r'bag closed', 10.0)
    if how == 'hang':
        eso.signal_group(signal.SIGCONT)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['recorder'] == 4
    run = load_run(bag)   # closed, readable, everything up to that step
    assert run.counts[T.ESTIMATE.name] == last_step + 1
    # The plant is one step ahead (L + 2 samples), or two when the killed ESO's last estimate
    # reached the controller but not the recorder (delivery to each reader is separate).
    assert last_step + 2 <= run.counts[T.MEASURED.name] <= last_step + 3


def test_bad_parameter_stops_node_with_one_line_error(ros_launch):
    plant = ros_launch.start_module('plant', 'hsv_plant.node', '--ros-args', '-p',
                                    'plant.mass_scale:=-1.0')
    ros_launch.wait_for_output(plant, r'error', 20.0)
    deadline = time.monotonic() + 10.0
    while plant.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)   # it stops by itself
    ros_launch.shutdown()
    assert ros_launch.exit_codes['plant'] == 2
    errors = [line for line in plant.lines() if ': error: ' in line]
    assert errors == ['plant: error: parameter plant.mass_scale = -1.0 is out of range: '
                      'allowed (0, 10]']


def _alive_with(arg):
    pids = []
    for d in Path('/proc').iterdir():
        if d.name.isdigit():
            try:
                stat = (d / 'stat').read_text()
                if stat[stat.rindex(')') + 2] in 'ZX':
                    continue
                if arg in (d / 'cmdline').read_bytes().decode(errors='replace'):
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


def test_run_script_ctrl_c_stops_everything_and_keeps_the_bag(ros_launch, tmp_path):
    run_dir = tmp_path / 'run'
    run = ros_launch.start_module('run', 'hsv_bringup.run', '--scenario', 'nominal', '--out',
                                  str(run_dir), '--domain-id', str(ros_launch.domain_id))
    ros_launch.wait_for_output(run, r't = +[1-9]\d*\.\d+ / 150 s', RUN_TIMEOUT_S)
    os.kill(run.pid, signal.SIGINT)           # Ctrl-C reaches the script (its own group)
    line = ros_launch.wait_for_output(run, r'bag closed \(readable, up to t = ([\d.]+) s',
                                      30.0)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['run'] == 130
    assert _alive_with(str(run_dir)) == []    # no node (forked or not) outlives the script
    data = load_run(run_dir / 'bag')
    assert data.counts[T.MEASURED.name] > 100
    assert float(line.group(1)) == pytest.approx(data.t_s[-1], abs=0.011)


def test_run_script_swaps_controller_and_prints_results(ros_launch, tmp_path):
    run = ros_launch.start_module('run', 'hsv_bringup.run', '--controller', 'adrc',
                                  '--scenario', 'nominal', '--duration', '2', '--out',
                                  str(tmp_path / 'run'), '--domain-id',
                                  str(ros_launch.domain_id))
    ros_launch.wait_for_output(run, r'nominal/adrc/node graph \|', RUN_TIMEOUT_S)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['run'] == 0
    assert 'adrc (eq. 36 standard form, gains paper' in run.output()
    record = json.loads((tmp_path / 'run' / 'metrics.json').read_text())
    timing = record['timing']                 # what scripts/bench.py reads of a graph run
    assert record['run']['duration_s'] == 2.0 and timing['steps'] == 200
    assert 0 < timing['loop_wall_s'] < timing['wall_s']
    assert timing['loop_step_us'] == pytest.approx(1e6 * timing['loop_wall_s'] / 200)


# The observer's b0 has no default (the run gives it): a standalone ESO gets one here.
ESO_B0 = ['-p', 'b0.a4_radps2:=[2.8]', '-p', 'b0.live_gain_per_pa:=2.5e-05']


@pytest.mark.parametrize('module,args,expected', [
    ('hsv_eso.node', ['-p', 'sample_rate_hz:=3.0', *ESO_B0],
     'eso: error: parameter sample_rate_hz = 3.0 does not give a whole number of nanoseconds'),
    ('hsv_eso.node', ['-p', 'b0.live_gain_per_pa:=2.5e-05'],
     'eso: error: parameter b0.a4_radps2 is required: it has no default'),
    ('hsv_plant.node', [],
     'plant: error: parameter initial.speed_mps is required: it has no default'),
    ('hsv_controller.node', ['-p', 'law:=adrc', '-p', 'adrc.gains:=/nonexistent/gains.yaml'],
     'controller: error: gain table /nonexistent/gains.yaml: cannot read'),
    ('hsv_reference.node', ['--params-file', '/nonexistent/params.yaml'],
     "reference: error: could not start ROS: failed to initialize rcl: Couldn't parse params "
     "file: '--params-file /nonexistent/params.yaml'"),
])
def test_node_start_errors_are_one_line(ros_launch, module, args, expected):
    node = ros_launch.start_module('node', module, '--ros-args', *args)
    deadline = time.monotonic() + 20.0
    while node.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)
    ros_launch.shutdown()
    assert ros_launch.exit_codes['node'] == 2
    errors = [line for line in node.lines() if ': error: ' in line]
    assert len(errors) == 1 and errors[0].startswith(expected), node.lines()
    assert not any('Traceback' in line for line in node.lines())


def test_clock_rate_and_recorder_selection_leave_the_loop_unchanged(ros_launch, tmp_path):
    """--clock-rate 10 and a recorder without true state and internals: every loop topic is
    the offline run's exactly, /clock ticks every 10th sample, and a node reading its ROS clock
    sees time advance in 0.1 s steps."""
    scenario = _scenario()
    watcher = ros_launch.start_module('watcher', '_clock_watcher')
    ros_launch.wait_for_output(watcher, r'watching', 20.0)
    bag = start_graph(ros_launch, scenario, 'adrc', tmp_path / 'graph', clock_every=10,
                      record_exclude='hsv/true_state,hsv/controller/internals', record_force=True)
    ros_launch.processes['recorder'].wait_for_status('complete', RUN_TIMEOUT_S)
    line = ros_launch.wait_for_output(watcher, r'clock: (\d+) values, first \[(\d+)\], '
                                      r'steps \[ns\]: ([\d ]+)$', 20.0)
    deadline = time.monotonic() + 10.0
    while watcher.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)        # it exits by itself on the end-of-run signal
    ros_launch.shutdown()
    ros_launch.assert_exit_codes()
    steps = {int(s) for s in line.group(3).split()}
    assert steps and all(s % 100_000_000 == 0 for s in steps), steps   # multiples of 0.1 s
    assert int(line.group(2)) % 100_000_000 == 0
    assert int(line.group(1)) >= DURATION_S * 10 / 2      # it saw most of the ticks
    simulate(scenario, 'adrc', tmp_path / 'offline')
    graph = {(t, ts): raw for t, ts, raw in raw_messages(bag)}
    offline = {(t, ts): raw for t, ts, raw in raw_messages(tmp_path / 'offline')}
    loop = {T.fully_qualified(t.name) for t in T.LOOP if t is not T.TRUE_STATE}
    assert {k: v for k, v in offline.items() if k[0] in loop} == {
        k: v for k, v in graph.items() if k[0] in loop}
    clocks = sorted(ts for t, ts in graph if t == '/clock')
    assert clocks == list(range(0, int(DURATION_S * 1e9) + 1, 100_000_000))
    assert not any(t in ('/hsv/true_state', '/hsv/controller/internals') for t, _ in graph)


def test_parameters_that_cannot_change_mid_run_are_refused(ros_launch):
    """``ros2 param set /eso eso.bandwidth_radps 7.0`` is refused with a reason: the observer's
    gains are fixed for a run (read-only descriptors), instead of succeeding and changing
    nothing."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    eso = ros_launch.start_module('eso', 'hsv_eso.node', '--ros-args', '-r', '__node:=eso',
                                  *ESO_B0)
    ros_launch.wait_for_output(eso, r'\[eso\]: started', 30.0)
    probe = ros_launch.ros
    client = probe.call(lambda: probe.node.create_client(SetParameters, '/eso/set_parameters'))
    assert client.wait_for_service(timeout_sec=20.0)
    request = SetParameters.Request(parameters=[Parameter(
        name='eso.bandwidth_radps', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                         double_value=7.0))])
    future = probe.call(lambda: client.call_async(request))
    deadline = time.monotonic() + 20.0
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.02)
    (result,) = future.result().results
    assert not result.successful and 'read-only' in result.reason
    ros_launch.shutdown()
