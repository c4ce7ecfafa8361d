"""Conformance checks of a control law (hsv_controller.law): what your tests call on your law,
and what the project's tests call on the shipped ones (docs/own-law.md)::

    from hsv_bringup.supervisor import Supervisor
    from hsv_testing.laws import check_law

    def test_my_law_conforms():
        check_law('my_law:LAW', Supervisor)   # a spec: module.path:NAME or a registered name
        # or the ControlLaw itself: check_law(LAW, Supervisor, spec='my_law:LAW')

:func:`check_law` runs every check below and returns a :class:`LawCheck`; each check is also
a function of its own (all but the last without ROS):

* :func:`assert_signature`: the kernel is compiled for the one signature
  ``hsv_controller.law.STEP_SIGNATURE`` (and only for it), returns a float64, and makes the
  first-class function the compiled loop holds (``LawSlot``);
* :func:`assert_kernel_equals_py_func`: the compiled kernel equals its plain-Python
  ``.py_func`` bit for bit (fin command, internals, state) on every case of
  :func:`default_inputs` and along a run of ``steps`` samples whose state evolves (without
  fastmath the same IEEE operations run in the same order; a difference is a bug such as a
  global frozen at compile time). The comparison is :func:`hsv_testing.kernels.result_difference`;
* :func:`assert_kernel_output`: on every case the command is a finite float and every declared
  internal is written and finite (``hsv_controller.law.check_kernel``);
* :func:`assert_bad_parameters_refused`: every declared parameter refuses a value outside its
  declared range (a non-finite number, below ``lo``, above ``hi``, a string not in
  ``choices``, a non-boolean) with a one-line ``ConfigError`` naming the parameter;
* :func:`assert_node_matches_kernel`: the generic controller node (``hsv_controller.node``)
  started as a process with ``law:=SPEC`` on a ROS domain of its own, fed one sample of inputs
  by a probe, publishes the fin command and internals the kernel gives for that sample, bit
  for bit, and stops with exit code 0 on SIGINT.

Dependencies: this module checks a law of hsv_controller's law interface and reaches the
controller through hsv_controller and hsv_msgs_py (imported when a check runs): whoever calls
it has both. It does not declare them (every package's tests depend on hsv_testing, so a
dependency back would be a cycle); the node check is given its supervisor, as
:mod:`hsv_testing.launch` is.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import typing
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from hsv_testing.kernels import result_difference
from hsv_testing.launch import Launcher, SupervisorLike

__all__ = ['LawCheck', 'check_law', 'resolve_law', 'default_inputs', 'assert_signature',
           'assert_kernel_equals_py_func', 'assert_kernel_output',
           'assert_bad_parameters_refused', 'assert_node_matches_kernel', 'NODE_TIMEOUT_S']

SAMPLE_RATE_HZ = 100.0        # the shipped scenarios' rate (hsv_msgs_py.config.sample_rate_param)
STEPS = 200                   # samples of the stateful run compared with the py_func
# Node start (interpreter, rclpy, the law's kernel from numba's cache, ~1-3 s) and discovery,
# with room for a loaded CI machine; every wait of the node check is bounded by it.
NODE_TIMEOUT_S = 60.0


class LawCheck(NamedTuple):
    """What :func:`check_law` checked."""

    name: str                  # the law's name
    spec: str                  # the spec the node was started with
    cases: int                 # input cases of the kernel checks
    steps: int                 # samples of the stateful py_func run
    bad_values: int            # out-of-range parameter values refused
    node_fin_cmd_rad: float    # the node's command for the one sample (= the kernel's)


def _iface() -> Any:
    import hsv_controller.law as L
    return L


def resolve_law(law_or_spec: Any, spec: str | None = None) -> tuple[Any, str]:
    """(law, spec): a spec string through the registry, or a ControlLaw (its spec: ``spec``,
    else its name when that is registered to this very law)."""
    from hsv_controller.registry import get_law, law_names
    L = _iface()
    if isinstance(law_or_spec, str):
        return get_law(law_or_spec), law_or_spec
    assert isinstance(law_or_spec, L.ControlLaw), (
        f'{law_or_spec!r} is not a hsv_controller.law.ControlLaw nor a spec string')
    if spec is not None:
        assert get_law(spec) is law_or_spec, f'spec {spec!r} names another law'
        return law_or_spec, spec
    # registered: shipped or an entry point (a name this process alone knows, from a
    # module.path:NAME loaded earlier, would not start the node in another process)
    registered = (law_or_spec.name in law_names()
                  and get_law(law_or_spec.name) is law_or_spec)
    assert registered, (f'law {law_or_spec.name} is not registered under its name: pass '
                        "spec='module.path:NAME' (the node is started with it)")
    return law_or_spec, law_or_spec.name


def default_inputs(sample_time_s: float = 1.0 / SAMPLE_RATE_HZ) -> list[tuple[str, Any]]:
    """(label, LawInputs) cases around the shipped scenarios' flight: b0 = a4 ≈ 2.8 1/s², pitch
    errors of a few degrees, disturbance estimates up to a few rad/s², the ESO's estimates off
    the measurement, early and late times (gain schedules)."""
    u = _iface().LawInputs
    T = sample_time_s
    return [
        ('level flight', u(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.8, T)),
        ('pitch-up step', u(1.5, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 2.8, T)),
        ('overshoot, negative rate', u(3.2, 0.05, 0.0, 0.0, 0.07, -0.1, 0.069, -0.09, -0.4,
                                       2.7, T)),
        ('tracking a ramp', u(10.0, 0.02, 0.01, 0.001, 0.0195, 0.011, 0.0196, 0.0108, 0.3,
                              2.9, T)),
        ('large disturbance', u(25.0, -0.03, 0.0, 0.0, -0.01, 0.02, -0.012, 0.018, 3.5, 2.8, T)),
        ('estimate off the measurement', u(40.0, 0.0, 0.0, 0.0, 0.001, 0.0, 0.004, -0.01, 0.05,
                                           2.5, T)),
        ('low control gain', u(80.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, T)),
        ('end of the run', u(149.99, -0.05, -0.005, 0.0, -0.045, -0.004, -0.046, -0.0041, -0.2,
                             3.1, T)),
    ]


def _run_inputs(steps: int, sample_time_s: float) -> list[Any]:
    """A run of inputs: a smooth reference, the pitch lagging it, the ESO close to it."""
    u = _iface().LawInputs
    out = []
    for k in range(steps):
        t = k * sample_time_s
        w = 0.8
        ref, ref_d, ref_dd = 0.05 * math.sin(w * t), 0.05 * w * math.cos(w * t), \
            -0.05 * w * w * math.sin(w * t)
        phi, rate = 0.05 * math.sin(w * t - 0.2), 0.05 * w * math.cos(w * t - 0.2)
        out.append(u(t, ref, ref_d, ref_dd, phi, rate, phi + 1e-4 * math.cos(3 * t),
                     rate - 1e-4 * math.sin(3 * t), 0.3 * math.sin(0.5 * t), 2.8 + 0.1 * t,
                     sample_time_s))
    return out


def assert_signature(law: Any) -> None:
    """The kernel is compiled for STEP_SIGNATURE only, returns float64, and its slot builds."""
    L = _iface()
    step = law.step
    assert hasattr(step, 'py_func'), f'law {law.name}: step {step!r} is not a numba kernel'
    assert step.signatures == [L.STEP_SIGNATURE.args], (
        f'law {law.name}: step is compiled for {step.signatures}, expected only '
        f'{L.STEP_SIGNATURE.args} (hsv_controller.law.STEP_SIGNATURE)')
    (sig,) = step.nopython_signatures
    assert sig.return_type == L.STEP_SIGNATURE.return_type, (
        f'law {law.name}: step returns {sig.return_type}, expected '
        f'{L.STEP_SIGNATURE.return_type}')
    assert L.LawSlot(law).__wrapper_address__() != 0, f'law {law.name}: no compiled address'


def _call(fn: Callable, p: np.ndarray, s: np.ndarray, u: Any, n: int
          ) -> tuple[float, np.ndarray, np.ndarray]:
    """(fin, internals, state after) of one call on copies; internals start as NaN (unwritten
    ones show)."""
    s = s.copy()
    out = np.full(n, np.nan)
    fin = fn(p.copy(), s, u, out)
    return fin, out, s


def assert_kernel_equals_py_func(law: Any, cfg: Any | None = None,
                                 inputs: Sequence[tuple[str, Any]] | None = None,
                                 steps: int = STEPS) -> int:
    """Compiled kernel == ``.py_func``, bit for bit, on each case (from the initial state) and
    along ``steps`` samples (each from its own evolving state). Returns the cases compared."""
    cfg = law.config() if cfg is None else cfg
    cases = default_inputs() if inputs is None else list(inputs)
    p, s0 = law.arrays(cfg, cases[0][1].sample_time_s if cases else 1.0 / SAMPLE_RATE_HZ)
    n = len(law.internals)
    for label, u in cases:
        d = result_difference(_call(law.step, p, s0, u, n), _call(law.step.py_func, p, s0, u, n))
        assert d == 0.0, (f'law {law.name}, case {label!r}: compiled kernel and py_func differ '
                          f'by {d!r} (fin command, internals, state) on {u}')
    sc, sp = s0.copy(), s0.copy()
    for k, u in enumerate(_run_inputs(steps, 1.0 / SAMPLE_RATE_HZ)):
        a = _call(law.step, p, sc, u, n)
        b = _call(law.step.py_func, p, sp, u, n)
        d = result_difference(a, b)
        assert d == 0.0, (f'law {law.name}, run sample {k}: compiled kernel and py_func differ '
                          f'by {d!r} (fin command, internals, state) on {u}')
        sc, sp = a[2], b[2]
    return len(cases)


def assert_kernel_output(law: Any, cfg: Any | None = None,
                         inputs: Sequence[tuple[str, Any]] | None = None) -> int:
    """On every case: a finite float command, every internal written and finite."""
    L = _iface()
    cases = default_inputs() if inputs is None else list(inputs)
    for label, u in cases:
        try:
            fin, _ = L.check_kernel(law, cfg, u)
        except L.LawError as exc:
            raise AssertionError(f'case {label!r}: {exc}') from None
        assert isinstance(fin, float), f'law {law.name}: step returned {type(fin).__name__}'
    return len(cases)


def _bad_values(hint: Any, spec: Any) -> list[Any]:
    """Values outside a field's declared set (none for an undeclared field)."""
    if spec is None:
        return []
    if hint is bool:
        return ['yes']
    if hint is str:
        return ['not one of the choices'] if spec.choices is not None else []
    if hint in (float, int):
        out: list[Any] = [math.inf] if hint is float else []
        if spec.lo is not None:
            out.append(spec.lo if spec.lo_open else spec.lo - max(1.0, abs(spec.lo)))
        if spec.hi is not None:
            out.append(spec.hi if spec.hi_open else spec.hi + max(1.0, abs(spec.hi)))
        return [hint(v) if hint is int else float(v) for v in out]
    return []


def assert_bad_parameters_refused(law: Any) -> int:
    """Every out-of-range value of every declared parameter (nested sections too) is refused
    by the config dataclass with one ConfigError line naming it. Returns how many."""
    from hsv_msgs_py.config import ConfigError

    def walk(cls: type, base: Any, path: str) -> int:
        hints = typing.get_type_hints(cls)
        count = 0
        for f in dataclasses.fields(cls):
            hint, spec, value = hints[f.name], f.metadata.get('spec'), getattr(base, f.name)
            if dataclasses.is_dataclass(hint) and dataclasses.is_dataclass(value):
                count += walk(hint, value, f'{path}{f.name}.')
                continue
            for bad in _bad_values(hint, spec):
                try:
                    dataclasses.replace(base, **{f.name: bad})
                except ConfigError as exc:
                    msg = str(exc)
                    assert '\n' not in msg and f.name in msg, (
                        f'law {law.name}: {path}{f.name} = {bad!r} refused, but not with one '
                        f'line naming it: {msg!r}')
                    count += 1
                else:
                    raise AssertionError(
                        f'law {law.name}: {path}{f.name} = {bad!r} accepted, outside its '
                        f'declared {spec.allowed()} (call hsv_msgs_py.config.validate(self) in '
                        'the config\'s __post_init__)')
        return count

    return walk(law.config, law.config(), f'{law.name}.')


def _ros_value(value: Any) -> str:
    """A ``-p name:=value`` value that ROS reads back as the same value and type."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_ros_value(v) for v in value) + ']'
    return json.dumps(value) if isinstance(value, str) else str(value)


def _child_pythonpath(env: dict[str, str]) -> str:
    """The child's PYTHONPATH: this process's sys.path beyond the interpreter's own (the test's
    directories, a module.path:NAME law's), then the one the supervisor gives."""
    roots = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    extra = [p for p in sys.path if p and os.path.isdir(p)
             and not any(os.path.realpath(p).startswith(r + os.sep) for r in roots)]
    return os.pathsep.join([*extra, *filter(None, [env.get('PYTHONPATH')])])


def assert_node_matches_kernel(law_or_spec: Any, new_supervisor: Callable[[], SupervisorLike],
                               spec: str | None = None, cfg: Any | None = None,
                               inputs: Any | None = None,
                               timeout_s: float = NODE_TIMEOUT_S) -> float:
    """The generic controller node hosting the law gives, for one sample, the kernel's fin
    command and internals bit for bit. ``new_supervisor()``: a supervisor on a free ROS domain
    (``hsv_bringup.supervisor.Supervisor``). Returns the fin command."""
    from hsv_controller.core import controller_config
    from hsv_msgs_py import topics as T
    from hsv_msgs_py.config import flatten
    law, spec = resolve_law(law_or_spec, spec)
    cfg = law.config() if cfg is None else cfg
    period_ns = T.sample_time_ns(SAMPLE_RATE_HZ)
    u = inputs if inputs is not None else default_inputs()[2][1]
    t_ns = round(u.t_s * 1e9 / period_ns) * period_ns
    u = u._replace(t_s=T.seconds(t_ns), sample_time_s=T.seconds(period_ns))
    p, s = law.arrays(cfg, u.sample_time_s)
    want_fin, want_out, _ = _call(law.step, p, s, u, len(law.internals))
    # The probe stands in for the plant on hsv/fin_cmd and the recorder on the internals: with
    # fin_cmd "unrecorded" the node's ready gate waits for one subscription on each.
    params = {**flatten(controller_config(spec, SAMPLE_RATE_HZ, cfg)),
              'unrecorded_topics': T.FIN_CMD.name}
    args = [a for k, v in params.items() for a in ('-p', f'{k}:={_ros_value(v)}')]
    with Launcher(new_supervisor()) as launch:
        try:
            env = {'PYTHONPATH': _child_pythonpath(launch.environment())}
            node = launch.start_module('controller', 'hsv_controller.node', '--ros-args', '-r',
                                       '__node:=controller', *args, env=env)
            ros = launch.ros
            qos = T.qos_profile(T.QOS_LOOP)
            fins = ros.subscribe(T.FIN_CMD.name, T.message_class(T.FIN_CMD.type_name), qos,
                                 raw=True)
            internals = ros.subscribe(T.INTERNALS.name, T.message_class(T.INTERNALS.type_name),
                                      qos, raw=True)
            pubs = {t.name: ros.create_publisher(T.message_class(t.type_name), t.name, qos)
                    for t in (T.REFERENCE, T.MEASURED, T.ESTIMATE)}
            node.wait_for_status('ready', timeout_s)
            for topic, pub in pubs.items():
                ros.wait_for_subscribers(topic, 1, timeout_s)
                assert pub.get_subscription_count() >= 1, f'{topic}: the node is not matched'
            pubs[T.REFERENCE.name].publish(T.REFERENCE_CODEC.encode(
                t_ns, u.phi_r_rad, u.phi_r_dot_radps, u.phi_r_ddot_radps2))
            pubs[T.MEASURED.name].publish(T.MEASURED_CODEC.encode(
                t_ns, (u.pitch_rad, 0.0), (u.rate_radps, 0.0)))
            pubs[T.ESTIMATE.name].publish(T.ESTIMATE_CODEC.encode(
                t_ns, (u.x1_hat_rad, u.x2_hat_radps, u.f_hat_radps2, u.b0_radps2)))
            got_ns, got_fin = T.fin_cmd_from_raw(fins.wait_for(None, timeout_s))
            got_t, got_out = T.named_from_raw(T.INTERNALS, internals.wait_for(None, timeout_s),
                                              law.fields)
            launch.shutdown()
            launch.assert_exit_codes({'controller': 0})
        except BaseException:
            print(f'[law check {law.name}, domain {launch.domain_id}]\n{launch.report()}')
            raise
    assert got_ns == got_t == t_ns, f'stamps {got_ns}, {got_t}, sent {t_ns}'
    assert got_fin == want_fin, (f'law {law.name}: the node commanded {got_fin!r}, the kernel '
                                 f'{want_fin!r} for {u}')
    diff = [n for n, a, b in zip(law.fields, got_out, want_out) if a != b]
    assert not diff, f'law {law.name}: the node\'s internals {diff} differ from the kernel\'s'
    return got_fin


def check_law(law_or_spec: Any, new_supervisor: Callable[[], SupervisorLike],
              spec: str | None = None, cfg: Any | None = None) -> LawCheck:
    """Every conformance check of the module docstring on one law (``cfg``: its parameters,
    default its defaults)."""
    law, spec = resolve_law(law_or_spec, spec)
    cfg = law.config() if cfg is None else cfg
    assert_signature(law)
    cases = assert_kernel_equals_py_func(law, cfg)
    assert_kernel_output(law, cfg)
    bad = assert_bad_parameters_refused(law)
    fin = assert_node_matches_kernel(law, new_supervisor, spec, cfg)
    return LawCheck(law.name, spec, cases, STEPS, bad, fin)
