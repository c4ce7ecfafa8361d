"""The conformance helper (hsv_testing.laws) fails where a law breaks the interface, with a
message that says which law and what: a compiled kernel that differs from its py_func (a
global frozen at compile time), an internal left unwritten, a NaN command, a config that does
not validate its ranges, a kernel compiled for another signature, a law object that is not
registered under its name. Without ROS: the node check runs in test_own_law_package.py."""
from __future__ import annotations

import math
import sys
import types

import pytest
from _own_law import write_files

from hsv_controller.registry import get_law
from hsv_msgs_py.kernels import njit
from hsv_testing import laws as H

HEAD = '''import dataclasses
import math

from hsv_controller.law import ControlLaw, law_kernel
from hsv_msgs_py.config import param, validate


@dataclasses.dataclass(frozen=True)
class Cfg:
    gain_ps2: float = param(10.0, unit='1/s^2', doc='gain', lo=0.0, hi=100.0)
    mode: str = param('a', doc='a mode', choices=('a', 'b'))

    def __post_init__(self):
        validate(self)

'''
MODULES = {
    # numba freezes a global's value when it compiles; the py_func reads the current one
    'conf_frozen': HEAD + '''
SCALE = 1.0


@law_kernel
def step(p, s, u, out):
    out[0] = SCALE
    return SCALE * p[0] * (u.phi_r_rad - u.pitch_rad)


LAW = ControlLaw(name='conf_frozen', config=Cfg, step=step, internals=(('scale', '-'),))
SCALE = 2.0
''',
    'conf_unwritten': HEAD + '''
@law_kernel
def step(p, s, u, out):
    out[0] = u.t_s
    return p[0] * (u.phi_r_rad - u.pitch_rad)


LAW = ControlLaw(name='conf_unwritten', config=Cfg, step=step,
                 internals=(('t_s', 's'), ('e_rad', 'rad')))
''',
    'conf_nan': HEAD + '''
@law_kernel
def step(p, s, u, out):
    out[0] = u.t_s
    return math.nan if u.t_s > 20.0 else p[0] * (u.phi_r_rad - u.pitch_rad)


LAW = ControlLaw(name='conf_nan', config=Cfg, step=step, internals=(('t_s', 's'),))
''',
    # the ranges are declared, but __post_init__ does not check them
    'conf_unvalidated': HEAD.replace('        validate(self)', '        pass') + '''
@law_kernel
def step(p, s, u, out):
    out[0] = p[0]
    return p[0] * (u.phi_r_rad - u.pitch_rad)


LAW = ControlLaw(name='conf_unvalidated', config=Cfg, step=step, internals=(('g', '1/s^2'),))
''',
    # a law with state: an integrator of the error (its state must match the py_func's too)
    'conf_good': HEAD + '''
@law_kernel
def step(p, s, u, out):
    e = u.phi_r_rad - u.pitch_rad
    s[0] += e * u.sample_time_s
    out[0], out[1] = e, s[0]
    return (p[0] * e + s[0]) / u.b0_radps2


def init(cfg):
    return [0.0]


LAW = ControlLaw(name='conf_good', config=Cfg, step=step, init=init,
                 internals=(('e_rad', 'rad'), ('integral_rad_s', 'rad s')))
''',
}


@pytest.fixture(scope='module')
def laws(tmp_path_factory):
    root = write_files(tmp_path_factory.mktemp('conformance'),
                       {f'{n}.py': text for n, text in MODULES.items()})
    sys.path.insert(0, str(root))
    try:
        yield {n: get_law(f'{n}:LAW') for n in MODULES}
    finally:
        sys.path.remove(str(root))


def test_a_conforming_law_passes_every_check_without_ros(laws):
    law = laws['conf_good']
    H.assert_signature(law)
    assert H.assert_kernel_equals_py_func(law) == len(H.default_inputs())
    assert H.assert_kernel_output(law) == len(H.default_inputs())
    # gain_ps2: inf, -1, 101; mode: a string not in its choices
    assert H.assert_bad_parameters_refused(law) == 4
    assert H.resolve_law(law, 'conf_good:LAW') == (law, 'conf_good:LAW')


def test_a_kernel_that_differs_from_its_py_func_fails(laws):
    with pytest.raises(AssertionError, match=r"law conf_frozen, case 'level flight': compiled "
                       r'kernel and py_func differ by'):
        H.assert_kernel_equals_py_func(laws['conf_frozen'])


def test_an_unwritten_internal_fails(laws):
    with pytest.raises(AssertionError, match=r"case 'level flight': law conf_unwritten: step "
                       r'left internals e_rad not finite'):
        H.assert_kernel_output(laws['conf_unwritten'])


def test_a_nan_command_fails(laws):
    with pytest.raises(AssertionError, match=r"case 'large disturbance': law conf_nan: step "
                       r'returned fin_cmd_rad = nan'):
        H.assert_kernel_output(laws['conf_nan'])


def test_a_config_that_does_not_check_its_ranges_fails(laws):
    with pytest.raises(AssertionError, match=r'law conf_unvalidated: conf_unvalidated.gain_ps2 '
                       r'= inf accepted, outside its declared \[0, 100\] 1/s\^2'):
        H.assert_bad_parameters_refused(laws['conf_unvalidated'])


def _double(x):
    return 2.0 * x


def test_a_kernel_of_another_signature_fails():
    other = njit(signature_or_function='float64(float64)')(_double)
    fake = types.SimpleNamespace(name='fake', step=other)
    with pytest.raises(AssertionError, match=r'law fake: step is compiled for \[\(float64,\)\]'):
        H.assert_signature(fake)


def test_a_law_object_needs_its_spec_unless_registered_by_name(laws):
    with pytest.raises(AssertionError, match=r"law conf_good is not registered under its "
                       r"name: pass spec='module.path:NAME'"):
        H.resolve_law(laws['conf_good'])


@pytest.mark.parametrize('name', ['backstepping', 'adrc', 'sliding_mode'])
def test_the_shipped_laws_pass_the_checks_without_ros(name):
    law = get_law(name)
    H.assert_signature(law)
    H.assert_kernel_equals_py_func(law)
    H.assert_kernel_output(law)
    assert H.assert_bad_parameters_refused(law) > 0


def test_the_bad_values_cover_every_declared_bound():
    from hsv_msgs_py.config import FieldSpec
    spec = FieldSpec(unit='s', doc='', lo=0.0, hi=10.0, lo_open=True)
    assert H._bad_values(float, spec) == [math.inf, 0.0, 20.0]
    assert H._bad_values(int, FieldSpec(unit='', doc='', lo=1, hi=5)) == [0, 10]
    assert H._bad_values(bool, FieldSpec(unit='', doc='')) == ['yes']
    assert H._bad_values(str, FieldSpec(unit='', doc='')) == []          # a free string
