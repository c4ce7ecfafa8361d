"""The math, the cores, the offline runner, the batch engine, the bag tools that read and the
studies import no rclpy (they run without ROS). Only the modules below talk to ROS; every other
module of every package must import without it, so a new module is checked automatically."""
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'

ROS_MODULES = {
    'hsv_msgs_py.rosnode',           # the node base class
    'hsv_plant.node', 'hsv_eso.node', 'hsv_controller.node', 'hsv_reference.node',
    'hsv_bringup.recorder', 'hsv_bringup.liveview', 'hsv_bringup.run', 'hsv_bringup.warm',
    'hsv_bringup.replay',
}


def _modules():
    for pkg in sorted(p for p in SRC.iterdir() if (p / p.name / '__init__.py').exists()):
        yield pkg.name
        for info in pkgutil.iter_modules([str(pkg / pkg.name)]):
            yield f'{pkg.name}.{info.name}'


ROS_FREE_MODULES = [m for m in _modules() if m not in ROS_MODULES]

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


def test_the_list_of_ros_modules_names_real_modules():
    assert set(_modules()) >= ROS_MODULES, ROS_MODULES - set(_modules())
    assert len(ROS_FREE_MODULES) > 40


@pytest.mark.parametrize('module', ROS_FREE_MODULES)
def test_module_imports_without_rclpy(module):
    proc = subprocess.run([sys.executable, '-c', PROBE, module], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr.strip().splitlines()[-1:]
