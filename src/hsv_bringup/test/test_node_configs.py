"""The facts every node's configuration shares are declared once: the loop's timing
(``sample_rate_hz``, ``duration_s``: hsv_msgs_py.config; also the scenario's and the tuner's),
the roles (hsv_msgs_py.topics) and
the live view's address (hsv_bringup.recording); each place that needs them derives them."""
import dataclasses

import pytest

from hsv_bringup import graph
from hsv_bringup.recording import LIVE_VIEW_HOST, LIVE_VIEW_PORT, RecorderConfig
from hsv_bringup.run import build_run_parser
from hsv_bringup.scenario import Scenario
from hsv_controller.core import ControllerNodeConfig
from hsv_design.tuning import TuningConfig
from hsv_eso.core import EsoNodeConfig
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import ConfigError, duration_param, sample_rate_param
from hsv_plant.core import PlantNodeConfig
from hsv_reference.core import ReferenceNodeConfig

TIMED = {PlantNodeConfig: ('sample_rate_hz', 'duration_s'),
         ReferenceNodeConfig: ('sample_rate_hz', 'duration_s'),
         EsoNodeConfig: ('sample_rate_hz',), ControllerNodeConfig: ('sample_rate_hz',),
         RecorderConfig: ('sample_rate_hz', 'duration_s'),
         Scenario: ('sample_rate_hz', 'duration_s'), TuningConfig: ('sample_rate_hz',)}
DECLARED = {'sample_rate_hz': sample_rate_param(), 'duration_s': duration_param()}


def _field(cls, name):
    return next(f for f in dataclasses.fields(cls) if f.name == name)


@pytest.mark.parametrize('cls', list(TIMED), ids=lambda c: c.__name__)
def test_every_configuration_declares_the_timing_with_the_one_declaration(cls):
    for name in TIMED[cls]:
        f, one = _field(cls, name), DECLARED[name]
        assert f.metadata['spec'] == one.metadata['spec'] and f.default == one.default, name


@pytest.mark.parametrize('rate', [3.0, 0.5, 2e4])
def test_a_node_refuses_a_rate_as_the_scenario_does(rate):
    with pytest.raises(ConfigError) as node:
        ReferenceNodeConfig(sample_rate_hz=rate)
    with pytest.raises(ConfigError) as scenario:
        Scenario(sample_rate_hz=rate)
    assert str(node.value) == str(scenario.value) and 'sample_rate_hz' in str(node.value)


def test_the_roles_come_from_the_contract():
    assert PlantNodeConfig.__dataclass_fields__['wait_for_roles'].default == \
        ','.join(T.READY_ROLES) == 'reference,eso,controller,recorder'
    assert set(graph.NODE_MODULES) == set(T.ROLES)


def test_the_live_view_address_is_declared_once():
    args = build_run_parser().parse_args([])
    assert (args.live_view_host, args.live_view_port) == (LIVE_VIEW_HOST, LIVE_VIEW_PORT)
    assert (RecorderConfig().live_view_host, RecorderConfig().live_view_port) == (
        LIVE_VIEW_HOST, LIVE_VIEW_PORT)
    opts = graph.GraphOptions()
    assert (opts.live_view_host, opts.live_view_port) == (LIVE_VIEW_HOST, LIVE_VIEW_PORT)
