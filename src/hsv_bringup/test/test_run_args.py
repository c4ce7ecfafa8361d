"""hsv-run's --namespace and --ros-args (ROS-free: the nodes' command lines)."""
from __future__ import annotations

from pathlib import Path

import pytest

from hsv_bringup.graph import GraphOptions, node_arguments
from hsv_bringup.run import check_namespace, split_ros_args
from hsv_bringup.scenario import load_scenario, loop_nodes, node_configs, parameters_yaml
from hsv_msgs_py.config import ConfigError


@pytest.mark.parametrize(('text', 'ns'), [('/', '/'), ('run1', '/run1'), ('/a/b_2', '/a/b_2'),
                                          ('_x', '/_x')])
def test_namespace_allowed(text, ns):
    assert check_namespace(text) == ns


@pytest.mark.parametrize('text', ['1run', '/a//b', 'a/', 'a-b', 'a b', '/a/~', 'x' * 300])
def test_namespace_refused_in_one_line(text):
    with pytest.raises(ConfigError) as exc:
        check_namespace(text)
    assert f'--namespace {text!r} is not allowed' in str(exc.value)
    assert '\n' not in str(exc.value)


def test_ros_args_are_everything_after_the_marker():
    assert split_ros_args(['--duration', '1']) == (['--duration', '1'], ())
    assert split_ros_args(['--duration', '1', '--ros-args', '--log-level', 'debug',
                           '-p', 'a:=1']) == (['--duration', '1'],
                                              ('--log-level', 'debug', '-p', 'a:=1'))


def test_node_command_line():
    params = Path('/r/params.yaml')
    assert node_arguments('plant', params) == ['hsv', '--ros-args', '-r', '__node:=plant',
                                               '--params-file', '/r/params.yaml']
    opts = GraphOptions(namespace='/ns1', ros_args=('--log-level', 'debug'))
    assert node_arguments('eso', params, opts) == [
        'hsv', '--ros-args', '-r', '__node:=eso', '-r', '__ns:=/ns1', '--params-file',
        '/r/params.yaml', '--log-level', 'debug']


def test_parameter_file_names_the_nodes_in_their_namespace():
    nodes = loop_nodes(node_configs(load_scenario('nominal', []), 'backstepping'))
    root, ns = parameters_yaml(nodes), parameters_yaml(nodes, '/ns1')
    assert '\n/plant:' in '\n' + root and '\n/ns1/plant:' in '\n' + ns
    assert ns.replace('/ns1/', '/') == root          # the same parameters, other node names
