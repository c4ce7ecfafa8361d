"""The controller step the ROS controller node calls (ROS-free): any law of the law interface
(:mod:`hsv_controller.law`), kernel calls in, values out.

Per sample t_k the core takes the reference, the measurement and the ESO estimate stamped t_k
and returns the fin command for [t_k, t_k+1] (unsaturated: the plant applies σ(δ)δ, eq. 9) and
the law's internals (the named vector of ``hsv/controller/internals``), by calling the law's
compiled kernel, the same one the compiled loop calls.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import numpy as np

from hsv_controller.law import ControlLaw, LawError, LawInputs
from hsv_controller.registry import get_law
from hsv_msgs_py import topics as T
from hsv_msgs_py.config import param, sample_rate_param, validate


@functools.cache
def controller_config_class(spec: str, peer: str = '') -> type:
    """The controller node's configuration type for the law ``spec`` (its ROS parameters):
    ``sample_rate_hz``, ``law`` (the spec), the law's section ``<law name>.*`` and
    ``unrecorded_topics``. One type per law, so a node declares only its law's parameters.
    In a run with hand-overs (``peer``: the other law's spec) also ``peer_law``,
    ``starts_active`` and ``switch_at_s``: the node toggles between active and standby at the
    first sample at or after each of those times (:func:`switch_step`)."""
    law = get_law(spec)

    def post_init(self) -> None:
        validate(self)
        T.check_timing(self.sample_rate_hz)
        if peer:
            if get_law(self.peer_law).name == law.name:
                raise LawError(f'peer_law = {self.peer_law!r}: a hand-over needs two different '
                               f'laws, both are {law.name}')
            from hsv_msgs_py.config import strictly_increasing
            strictly_increasing('switch_at_s', self.switch_at_s)

    fields = [
        ('sample_rate_hz', float, sample_rate_param()),
        ('law', str, param(spec, doc='control law (registered name or module.path:NAME)',
                           choices=(spec,))),
        (law.name, law.config, param(law.config(), doc=law.doc or law.name)),
        ('unrecorded_topics', str, param('', doc=T.UNRECORDED_DOC)),
    ]
    if peer:
        fields += [
            ('peer_law', str, param(peer, doc='the other law of the hand-overs (its internals '
                                    'share the named vector)', choices=(peer,))),
            ('starts_active', bool, param(True, doc='this node flies the loop from t = 0 (else '
                                          'it tracks on standby until the first hand-over)')),
            ('switch_at_s', tuple[float, ...], param((), unit='s', doc='hand-over times: the '
                                                     'node toggles active/standby at the first '
                                                     'sample at or after each', lo=0.0)),
        ]
    return dataclasses.make_dataclass('ControllerNodeConfig', fields, frozen=True, namespace={
        '__post_init__': post_init, '__module__': __name__})


def switch_step(at_s: float, period_ns: int) -> int:
    """The sample a hand-over at ``at_s`` takes effect: the first k with t_k >= at_s, in
    integer nanoseconds (k = ceil(round(at_s 1e9) / T_ns)); the node and the compiled loop
    both use this."""
    return -(-round(at_s * 1e9) // int(period_ns))


def internals_fields(cfg: Any) -> tuple[str, ...]:
    """The named vector of ``hsv/controller/internals`` for a controller configuration: the
    law's internals, or in a run with hand-overs both laws' (``<law>.<field>``, the initially
    active law first; the law on standby's values are NaN)."""
    law = get_law(cfg.law)
    peer = getattr(cfg, 'peer_law', '')
    if not peer:
        return law.fields
    first, second = (law, get_law(peer)) if cfg.starts_active else (get_law(peer), law)
    return (tuple(f'{first.name}.{f}' for f in first.fields)
            + tuple(f'{second.name}.{f}' for f in second.fields))


DEFAULT_LAW = 'backstepping'
# The controller node's configuration of the default law (the node reads ``law`` first and
# declares the type of its law: :func:`controller_config_class`).
ControllerNodeConfig = controller_config_class(DEFAULT_LAW)


def controller_config(spec: str, sample_rate_hz: float, law_cfg: Any | None = None,
                      peer: str = '', starts_active: bool = True,
                      switch_at_s: tuple[float, ...] = ()) -> Any:
    """The controller node's configuration of a run (``law_cfg``: the law's, default its
    defaults; ``peer`` etc.: a run with hand-overs)."""
    law = get_law(spec)
    cls = controller_config_class(spec, peer)
    extra = dict(peer_law=peer, starts_active=starts_active,
                 switch_at_s=tuple(float(t) for t in switch_at_s)) if peer else {}
    return cls(sample_rate_hz=sample_rate_hz, law=spec,
               **{law.name: law.config() if law_cfg is None else law_cfg}, **extra)


def law_of(cfg: Any) -> tuple[ControlLaw, Any]:
    """(law, the law's configuration) of a controller node configuration."""
    law = get_law(cfg.law)
    return law, getattr(cfg, law.name)


def describe_law(cfg: Any) -> str:
    """Which law and variant runs (printed in every output), and its hand-overs."""
    law, law_cfg = law_of(cfg)
    text = law.description(law_cfg)
    if getattr(cfg, 'peer_law', ''):
        times = ', '.join(f'{t:g}' for t in cfg.switch_at_s)
        text += (f'; hand-overs {"to" if cfg.starts_active else "from"} {cfg.peer_law} '
                 f'at {times} s')
    return text


class ControllerOutput(NamedTuple):
    fin_cmd_rad: float                 # δz for [t_k, t_k+1], unsaturated
    internals: tuple[float, ...]       # the law's named-vector values at t_k


class NonFiniteCommand(LawError):
    """The law returned a fin command that is NaN or infinite (the run stops)."""


class ControllerCore:
    """Stateful controller step; call :meth:`on_sample` once per sample, in order.

    In a run with hand-overs the core knows when it flies (:meth:`flies`): on standby it
    still steps every sample (its state tracks the loop it does not fly, the hot standby that
    makes the hand-over bumpless where the law allows), and its internals sit at their place
    in both laws' named vector (:func:`internals_fields`), the other law's values NaN."""

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg
        self.law, law_cfg = law_of(cfg)
        self.period_ns = T.sample_time_ns(cfg.sample_rate_hz)
        self.sample_time_s = T.seconds(self.period_ns)
        self.fields = internals_fields(cfg)
        self._params, self._state = self.law.arrays(law_cfg, self.sample_time_s)
        self._out = np.zeros(len(self.law.fields))
        self._describe = describe_law(cfg)
        peer = getattr(cfg, 'peer_law', '')
        self.starts_active = bool(getattr(cfg, 'starts_active', True))
        self.switch_steps = tuple(switch_step(t, self.period_ns)
                                  for t in getattr(cfg, 'switch_at_s', ()))
        self._switch_steps = np.array(self.switch_steps, dtype=np.int64)
        n_peer = len(get_law(peer).fields) if peer else 0
        self._offset = 0 if self.starts_active else n_peer
        self._blank = (math.nan,) * (len(self.fields) - len(self.law.fields))

    def flies(self, k: int) -> bool:
        """True when this core's law flies sample k (the schedule of ``switch_at_s``)."""
        from hsv_controller.kernels import hand_overs_done
        return self.starts_active == (hand_overs_done(self._switch_steps, k) % 2 == 0)

    def describe(self) -> str:
        return self._describe

    def on_sample(self, t_ns: int, phi_r: float, phi_r_dot: float, phi_r_ddot: float,
                  pitch_rad: float, rate_radps: float, x1_hat: float, x2_hat: float,
                  f_hat: float, b0: float) -> ControllerOutput:
        t_s = T.seconds(t_ns)
        u = LawInputs(t_s, float(phi_r), float(phi_r_dot), float(phi_r_ddot), float(pitch_rad),
                      float(rate_radps), float(x1_hat), float(x2_hat), float(f_hat), float(b0),
                      self.sample_time_s)
        fin = self.law.step(self._params, self._state, u, self._out)
        k = t_ns // self.period_ns
        if not math.isfinite(fin) and self.flies(k):
            raise NonFiniteCommand(f'law {self.law.name} returned fin_cmd_rad = {fin!r} at '
                                   f't = {t_s:.2f} s (sample {k})')
        own = tuple(float(v) for v in self._out)
        if not self._blank:
            return ControllerOutput(fin, own)
        if self._offset:
            return ControllerOutput(fin, self._blank + own)
        return ControllerOutput(fin, own + self._blank)
