"""The math, the cores and the offline runner import no rclpy (they run without ROS)."""
import importlib.util
import subprocess
import sys

import pytest

ROS_FREE_MODULES = [
    'hsv_msgs_py.config', 'hsv_msgs_py.topics', 'hsv_msgs_py.rosenv',
    'hsv_plant.vehicle', 'hsv_plant.atmosphere', 'hsv_plant.dynamics', 'hsv_plant.simulator',
    'hsv_plant.trim', 'hsv_plant.linearize', 'hsv_plant.schedule', 'hsv_plant.core',
    'hsv_reference.profiles', 'hsv_reference.core',
    'hsv_eso.eso', 'hsv_eso.core',
    'hsv_controller.backstepping', 'hsv_controller.adrc', 'hsv_controller.gains',
    'hsv_controller.tuning', 'hsv_controller.core',
    'hsv_bringup.scenario', 'hsv_bringup.metrics', 'hsv_bringup.bag', 'hsv_bringup.offline',
    'hsv_bringup.results', 'hsv_bringup.run', 'hsv_bringup.recorder', 'hsv_bringup.compare', 'hsv_bringup.inspect',
    'hsv_bringup.replay',
]

# Run in a fresh interpreter where importing rclpy fails loudly, then check it stayed absent.
PROBE = '''
import sys, importlib
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name == "rclpy" or name.startswith("rclpy."):
            raise ImportError("rclpy imported by " + MODULE)
sys.meta_path.insert(0, _Block())
MODULE = sys.argv[1]
importlib.import_module(MODULE)
assert "rclpy" not in sys.modules, "rclpy in sys.modules after importing " + MODULE
'''


@pytest.mark.parametrize('module', ROS_FREE_MODULES)
def test_module_imports_without_rclpy(module):
    assert importlib.util.find_spec(module) is not None, f'{module} does not exist'
    proc = subprocess.run([sys.executable, '-c', PROBE, module], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr.strip().splitlines()[-1:]
