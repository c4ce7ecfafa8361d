"""The whole node graph in ONE process: every node built with rclpy's usual keyword arguments
(its own ``context``) and its configuration object, spun by one executor. A contract test
without processes: the bag equals the offline runner's byte for byte, as the process graph's
does."""
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from hsv_bag.rosbag2 import open_bag
from hsv_bringup import rosenv
from hsv_bringup.graph import GraphOptions, node_parameters
from hsv_bringup.offline import simulate
from hsv_bringup.recorder import Recorder
from hsv_bringup.scenario import load_scenario
from hsv_controller.node import ControllerNode
from hsv_eso.node import EsoNode
from hsv_msgs_py import topics as T
from hsv_plant.node import PlantNode
from hsv_reference.node import ReferenceNode

pytestmark = pytest.mark.ros
# The node of each role, in the contract's start order (each node's name is its role, checked).
NODES = {T.RECORDER_ROLE: Recorder, T.REFERENCE_ROLE: ReferenceNode, T.ESO_ROLE: EsoNode,
         T.CONTROLLER_ROLE: ControllerNode, T.PLANT_ROLE: PlantNode}
DEADLINE_S = 120.0


@pytest.mark.parametrize('controller', ['backstepping', 'adrc'])
def test_nodes_built_in_one_process_give_the_offline_bag(tmp_path, controller):
    scenario = load_scenario('disturbed', ['duration_s=2.0'])
    cfgs = node_parameters(scenario, controller, tmp_path / 'graph', GraphOptions())
    (tmp_path / 'graph').mkdir()
    domain = rosenv.allocate_domain_id()
    rosenv.apply_ros_environment()     # before this process's first participant
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    nodes = {}
    try:
        nodes = {role: cls(cfgs[role], context=ctx) for role, cls in NODES.items()}
        assert [n.get_name() for n in nodes.values()] == [r for r in T.ROLES if r in NODES]
        executor = SingleThreadedExecutor(context=ctx)
        for node in nodes.values():
            executor.add_node(node)
        deadline = time.monotonic() + DEADLINE_S
        recorder = nodes[T.RECORDER_ROLE]
        while not recorder.complete and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
            for node in nodes.values():
                node.poll()
            failed = [f'{r}: {n.failure}' for r, n in nodes.items() if n.failure is not None]
            assert not failed, failed
        assert recorder.complete, 'the in-process graph did not complete'
    finally:
        for node in nodes.values():
            node.close()
            node.destroy_node()
        ctx.try_shutdown()
        rosenv.release_domain_id(domain)
    simulate(scenario, controller, tmp_path / 'offline')
    graph = list(open_bag(tmp_path / 'graph' / 'bag').iter_raw())
    offline = list(open_bag(tmp_path / 'offline').iter_raw())
    assert len(graph) == len(offline) == 201 * 7
    assert graph == offline
