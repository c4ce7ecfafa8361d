"""The colcon environment hook of hsv_bringup is what :mod:`hsv_bringup.rosenv` generates, is
registered in colcon.pkg and installed by setup.py, and sets exactly rosenv's variables."""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

from hsv_bringup import rosenv

PKG = Path(__file__).resolve().parents[1]


def test_shipped_hook_is_the_generated_one():
    shipped = (PKG / rosenv.COLCON_HOOK).read_text()
    assert shipped == rosenv.colcon_hook_text(), (
        f'{rosenv.COLCON_HOOK} is stale: regenerate it with '
        f'python -m hsv_bringup.rosenv --colcon-hook > src/hsv_bringup/{rosenv.COLCON_HOOK}')


def test_hook_is_registered_and_installed():
    hooks = json.loads((PKG / 'colcon.pkg').read_text())['hooks']
    assert hooks == [f'share/hsv_bringup/{rosenv.COLCON_HOOK}']
    assert f"['{rosenv.COLCON_HOOK}']" in (PKG / 'setup.py').read_text()
    assert (PKG / 'hsv_bringup' / 'config' / Path(rosenv.SHARE_PROFILE).name).is_file()


def test_sourced_hook_sets_exactly_the_variables_of_rosenv(tmp_path):
    removed = dict.fromkeys(rosenv.REMOVED_VARIABLES, 'x')
    base = {'PATH': os.environ.get('PATH', '/usr/bin:/bin'), 'ROS_DOMAIN_ID': '7', **removed}
    out = subprocess.run(
        ['sh', '-c', f'COLCON_CURRENT_PREFIX={tmp_path}; . "$1"; env', 'sh',
         str(PKG / rosenv.COLCON_HOOK)],
        env=base, capture_output=True, text=True, check=True).stdout
    env = dict(line.split('=', 1) for line in out.splitlines() if '=' in line)
    variables, gone = rosenv.ros_variables({})
    profile = str(tmp_path / rosenv.SHARE_PROFILE)
    expected = {k: (profile if k in rosenv.PROFILE_VARIABLES else v)
                for k, v in variables.items()}
    assert {k: env.get(k) for k in expected} == expected
    assert not [name for name in gone if name in env]
    assert env['ROS_DOMAIN_ID'] == '7'           # the domain is not the hook's


def test_unknown_argument_is_one_line_exit_2(capsys):
    assert rosenv.main(['--bogus']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and "'--bogus'" in err
