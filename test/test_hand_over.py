"""Managed controller nodes and a mid-run hand-over (controller.switch / --switch).

Verifies: the controller node is a lifecycle node with the standard services, and every
transition (deactivate, cleanup, configure, activate) works through ``~/change_state`` while
``~/get_state`` follows; a hand-over run of the node graph (two managed controller nodes, one
flying, one on standby) equals, byte for byte, the offline run with the same switch; the
offline hand-over is, before the switch, bit for bit the run of the first law alone, and after
it the second law's internals take over the named vector; the run record holds the switch and
the report gives the fin jump; a campaign takes the key and its rows equal the offline runs;
bad hand-overs are one line, exit 2, nothing written.
"""
import subprocess
import sys

import numpy as np
import pytest
from test_node_graph import RUN_TIMEOUT_S, assert_bags_equal, start_graph

from hsv_bag.runbag import load_run
from hsv_bringup import loop as L
from hsv_bringup.offline import run_trace, simulate
from hsv_bringup.scenario import load_scenario
from hsv_msgs_py import topics as T

DURATION_S = 4.0
SWITCH = 'controller.switch=[{at_s: 2.0, to: adrc}]'
SWITCH_K = 200                     # the first sample at or after 2.0 s at 100 Hz


def _scenario(*extra):
    return load_scenario('disturbed', [f'duration_s={DURATION_S}', *extra])


def test_offline_hand_over_is_the_first_law_then_the_second():
    alone = run_trace(_scenario(), 'backstepping')
    handed = run_trace(_scenario(SWITCH), 'backstepping')
    n_bs = 10
    assert handed.internals[:n_bs] == tuple(f'backstepping.{f}' for f in alone.internals)
    assert handed.internals[n_bs:][:2] == ('adrc.e_rad', 'adrc.e_dot_radps')
    k = SWITCH_K
    # Before the switch: the same run, bit for bit (the standby changes nothing it does not fly).
    assert np.array_equal(handed.trace[:k, :L.N_TRACE + n_bs], alone.trace[:k])
    assert np.isnan(handed.trace[:k, L.N_TRACE + n_bs:]).all()
    # From the switch on: ADRC's command flies and its internals fill the vector.
    assert np.isnan(handed.trace[k:, L.N_TRACE:L.N_TRACE + n_bs]).all()
    adrc_fin = handed.trace[k:, L.N_TRACE + n_bs + 5]          # adrc.fin_unsat_rad
    assert np.array_equal(handed.trace[k:, L.TR_FIN_CMD], adrc_fin)
    assert not np.array_equal(handed.trace[k:, L.TR_FIN_CMD], alone.trace[k:, L.TR_FIN_CMD])
    assert handed.info['switch'] == [{'at_s': 2.0, 'to': 'adrc', 'sample': k}]


def test_graph_hand_over_equals_offline(ros_launch, tmp_path):
    scenario = _scenario(SWITCH)
    bag = start_graph(ros_launch, scenario, 'backstepping', tmp_path / 'graph')
    assert T.STANDBY_ROLE in ros_launch.processes
    ros_launch.processes['recorder'].wait_for_status('complete', RUN_TIMEOUT_S)
    ros_launch.wait_for_output(T.STANDBY_ROLE, r'hand-over at t = 2.00 s \(sample 200\): now '
                               r'flying', 5.0)
    ros_launch.wait_for_output(T.CONTROLLER_ROLE, r'now on standby', 5.0)
    ros_launch.shutdown()
    ros_launch.assert_exit_codes()
    simulate(scenario, 'backstepping', tmp_path / 'offline')
    assert_bags_equal(bag, tmp_path / 'offline')
    run = load_run(bag)
    assert 'adrc.kp_ps2' in run.internals and 'backstepping.gamma_hat' in run.internals


def _get_state(probe, node):
    from lifecycle_msgs.srv import GetState
    client = probe.call(probe.node.create_client, GetState, f'/{node}/get_state')
    assert client.wait_for_service(timeout_sec=20.0), f'/{node}/get_state is not served'
    return client.call(GetState.Request(), timeout_sec=10.0).current_state.label


def _change_state(probe, node, transition_id):
    from lifecycle_msgs.srv import ChangeState
    client = probe.call(probe.node.create_client, ChangeState, f'/{node}/change_state')
    assert client.wait_for_service(timeout_sec=20.0)
    req = ChangeState.Request()
    req.transition.id = transition_id
    return client.call(req, timeout_sec=10.0).success


def test_controller_node_is_managed_with_the_standard_services(ros_launch, tmp_path):
    from lifecycle_msgs.msg import Transition

    from hsv_bringup.graph import GraphOptions, node_parameters, params_file
    nodes = node_parameters(_scenario(SWITCH), 'backstepping', tmp_path, GraphOptions())
    params = params_file(nodes, tmp_path)
    for role in (T.CONTROLLER_ROLE, T.STANDBY_ROLE):       # no loop: nothing else runs
        ros_launch.start_module(role, 'hsv_controller.node', '--ros-args', '-r',
                                f'__node:={role}', '--params-file', str(params))
    probe = ros_launch.ros
    assert _get_state(probe, T.CONTROLLER_ROLE) == 'active'
    assert _get_state(probe, T.STANDBY_ROLE) == 'inactive'
    node = T.CONTROLLER_ROLE
    for transition, label in ((Transition.TRANSITION_DEACTIVATE, 'inactive'),
                              (Transition.TRANSITION_CLEANUP, 'unconfigured'),
                              (Transition.TRANSITION_CONFIGURE, 'inactive'),
                              (Transition.TRANSITION_ACTIVATE, 'active')):
        assert _change_state(probe, node, transition), transition
        assert _get_state(probe, node) == label
    assert not _change_state(probe, node, Transition.TRANSITION_CONFIGURE)   # not from active
    ros_launch.shutdown()
    ros_launch.assert_exit_codes()


@pytest.mark.parametrize('args, expected', [
    (['--switch', '2'], "--switch '2' is not allowed: allowed T:LAW"),
    (['--switch', '2:backstepping'], "controller.switch[0].to = 'backstepping': that law is "
                                     'already flying'),
    (['--switch', '9:adrc'], 'controller.switch[0].at_s = 9.0 is after the run'),
    (['--switch', '2:nope'], "law 'nope' is not registered"),
    (['--switch', '1:adrc', '--switch', '2:sliding_mode'], 'hand-overs are between two laws'),
])
def test_bad_hand_over_is_one_line(tmp_path, args, expected):
    out = tmp_path / 'run'
    proc = subprocess.run([sys.executable, '-m', 'hsv_bringup.offline', '--duration',
                           str(DURATION_S), '--out', str(out), *args],
                          capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and expected in lines[0], proc.stderr
    assert not out.exists()


def test_a_campaign_takes_the_hand_over_and_its_rows_equal_the_offline_runs():
    from hsv_studies.campaign_plan import make_plan
    from hsv_studies.chunks import chunk_metrics, run_chunk, run_scenario
    plan = make_plan('disturbed', [f'duration_s={DURATION_S}', SWITCH], ['backstepping'], 3,
                     'paper', 1)
    out = run_chunk(plan.key(), [0, 1, 2])
    rows = chunk_metrics(plan, out)[0]
    for i, draw in enumerate(out['draws']):
        run = run_trace(run_scenario(plan, draw), 'backstepping')
        assert run.info['switch'][0]['sample'] == SWITCH_K
        assert rows[i] == run.metrics                    # the batch engine = the offline run
    no_switch = make_plan('disturbed', [f'duration_s={DURATION_S}'], ['backstepping'], 3,
                          'paper', 1)
    plain = chunk_metrics(no_switch, run_chunk(no_switch.key(), [0, 1, 2]))[0]
    assert all(a.rms_err_deg != b.rms_err_deg for a, b in zip(rows, plain))   # it took effect
