"""Adaptive backstepping pitch law, eqs. (21)-(26) of the paper (ROS-free).

Symbols (the paper's, kept inside the kernels below):

* ``x1 = phi`` pitch [rad], ``x2 = phi_dot`` pitch rate [rad/s] (measured or the ESO's x̂1, x̂2:
  the caller chooses, :attr:`BacksteppingConfig.feedback` only records the choice);
* ``f_hat`` the ESO's total-disturbance estimate x̂3 [rad/s²], ``b0`` the nominal input gain a4
  [1/s²] (the ESO's b0);
* ``e1 = phi_r − x1`` (21), ``chi1 = c1 e1 + phi_r_dot`` (21), ``e2 = chi1 − x2`` (22),
  ``chi1_dot = −c1² e1 + c1 e2 + phi_r_ddot`` (24);
* control (25): ``δz = (c/a4) γ̂ (χ̇1 − f̂ + η̂) e2 + (c2/a4) e2``;
* update laws (26): ``η̂̇ = λ1 c e2²``, ``γ̂̇ = λ2 c e2² γ̂³ (ϑ + η̂)`` with ``ϑ = |χ̇1 − f̂|``.

The equations are the kernels of :mod:`hsv_controller.kernels`; this module holds the
validated configuration and the Python face.

Two decisions the text forces (docs/control.md, "Adaptive backstepping"):

1. **Law.** (25) as printed multiplies γ̂ by ``(χ̇1 − f̂ + η̂)``; the proof (28)-(30) and the
   update law (26) use ``ϑ = |χ̇1 − f̂|``. ``law='printed'`` (default) runs (25) as printed;
   ``law='proof'`` runs ``(c/a4) γ̂ (|χ̇1 − f̂| + η̂) e2 + (c2/a4) e2``, the form the Lyapunov
   argument actually needs (its adaptive term always has the sign of e2). The two differ exactly
   when ``χ̇1 − f̂ < 0``.
2. **Bounded adaptation.** With e2 and ϑ + η̂ held, ``γ̂̇ = k γ̂³`` escapes in finite time
   ``t* = 1/(2 k γ̂(0)²)``, ``k = λ2 c e2² (ϑ + η̂)``. γ̂ estimates 1/γ with
   ``0 < γ ≤ σ(δz) ≤ 1`` (eq. 27), so it is bounded in principle; ``projection=True`` (default)
   keeps ``γ̂ ∈ [gamma_hat_min, gamma_hat_max]`` and ``η̂ ≤ eta_hat_max``.

Default projection box (choose deliberately, documented here):

* ``gamma_hat_min = 0.01``: γ̂ never decreases under (26) (its rate is ≥ 0), so the lower
  bound only has to admit the paper's γ̂(0) = 0.1; 0.01 does with a decade to spare.
* ``gamma_hat_max = 10``: γ̂ = 1/γ ≤ 10 ⇔ γ ≥ 0.1, i.e. the law may assume commands up to ten
  times the ±30° fin limit (σ = 0.1). The "meaningful" range of 1/γ is [1, ∞); the paper starts
  below it at 0.1, so the box spans [0.01, 10] rather than [1, 10].
* ``eta_hat_max = 5 rad/s²``: η bounds the ESO error |f̂ − f| (eq. 20). The whole ±30° fin gives
  about a4·0.52 ≈ 1.5 rad/s² at the design point (a4 ≈ 2.8 s⁻²) and the scaled disturbance is
  0.16 rad/s²; an error bound beyond ~3× the fin authority carries no information, so 5 stops
  η̂ drifting up under noise (η̂ only grows) without ever binding in a healthy run.

Discrete adaptation (:func:`backstepping_update`), integrator ``'exact'`` (default): e2 and
ϑ = |χ̇1 − f̂| are held over the sample (zero-order hold of the controller's own signals, as in
the 100 Hz loop). Then η̂ grows linearly, ``η̂(t+τ) = η̂ + λ1 c e2² τ`` (Euler is exact), and
(26) for γ̂ separates, ``d(γ̂⁻²)/dt = −2 λ2 c e2² (ϑ + η̂(t))``, whose closed form over one sample
is ``γ̂⁺ = γ̂ / sqrt(1 − 2 γ̂² K)`` with ``K = λ2 c e2² ∫(ϑ + η̂(τ)) dτ``; if ``2 γ̂² K ≥ 1`` the
exact solution escapes inside the sample (γ̂⁺ = inf). Projection clips to the box, which is the
exact projection of the continuous flow here because both estimates are non-decreasing (the
η̂ integral accounts for η̂ hitting its bound inside the sample). ``integrator='euler'`` is plain
forward Euler of (26) (for comparison with naive implementations; it lags the true escape).
"""
from __future__ import annotations

import dataclasses
import functools
import math

from hsv_controller import kernels as K
from hsv_controller.kernels import BacksteppingOutput, BacksteppingParams, BacksteppingState
from hsv_controller.law import ControlLaw
from hsv_msgs_py.config import ConfigError, param, validate

__all__ = ['BacksteppingConfig', 'BacksteppingState', 'BacksteppingOutput', 'BacksteppingParams',
           'compile_backstepping', 'backstepping_init', 'backstepping_command',
           'backstepping_update', 'gamma_escape_time_s', 'LAW', 'BACKSTEPPING_FIELDS']

# Internals of hsv/controller/internals (units in the names; the estimates before the update).
BACKSTEPPING_FIELDS = ('e1_rad', 'e2_radps', 'chi1_radps', 'chi1_dot_radps2', 'eta_hat_radps2',
                       'gamma_hat', 'adaptive_rad', 'linear_rad', 'b0_radps2', 'fin_unsat_rad')
_UNITS = ('rad', 'rad/s', 'rad/s', 'rad/s^2', 'rad/s^2', '-', 'rad', 'rad', '1/s^2', 'rad')


@dataclasses.dataclass(frozen=True)
class BacksteppingConfig:
    """Adaptive backstepping gains (YAML ``controller.backstepping:``); paper values by default."""

    c1: float = param(10.0, unit='1/s', doc='virtual-control gain c1 of eq. (21)', lo=0.0,
                      lo_open=True, hi=1e4)
    c2: float = param(20.0, unit='1/s', doc='linear feedback gain c2 of eq. (25)', lo=0.0,
                      hi=1e4)
    c: float = param(3.0, unit='s/rad', doc='adaptive feedback gain c of eqs. (25)-(26)', lo=0.0,
                     hi=1e4)
    lambda1: float = param(0.1, doc='adaptation rate lambda1 of eta_hat, eq. (26)', lo=0.0,
                           hi=1e4)
    lambda2: float = param(0.1, doc='adaptation rate lambda2 of gamma_hat, eq. (26)', lo=0.0,
                           hi=1e4)
    gamma_hat0: float = param(0.1, doc='initial gamma_hat (estimate of 1/gamma), paper 0.1',
                              lo=0.0, lo_open=True, hi=1e6)
    eta_hat0: float = param(0.1, unit='rad/s^2',
                            doc='initial eta_hat (bound of |f_hat - f|, eq. 20), paper 0.1',
                            lo=0.0, hi=1e6)
    law: str = param('printed', doc="'printed': eq. (25) as printed, gamma_hat*(chi1_dot - "
                     "f_hat + eta_hat); 'proof': gamma_hat*(|chi1_dot - f_hat| + eta_hat) as in "
                     'the proof (28)-(30)', choices=('printed', 'proof'))
    projection: bool = param(True, doc='clip gamma_hat to [gamma_hat_min, gamma_hat_max] and '
                             'eta_hat to [0, eta_hat_max] after every update')
    gamma_hat_min: float = param(0.01, doc='projection lower bound of gamma_hat', lo=0.0,
                                 lo_open=True, hi=1e6)
    gamma_hat_max: float = param(10.0, doc='projection upper bound of gamma_hat (gamma >= '
                                 '1/gamma_hat_max)', lo=0.0, lo_open=True, hi=1e6)
    eta_hat_max: float = param(5.0, unit='rad/s^2', doc='projection upper bound of eta_hat',
                               lo=0.0, hi=1e6)
    integrator: str = param('exact', doc="discrete update of (26): 'exact' closed form with e2 "
                            "held over the sample, or 'euler' (forward Euler)",
                            choices=('exact', 'euler'))
    feedback: str = param('measured', doc="states feeding e1, e2: 'measured' pitch and rate or "
                          "the ESO's 'estimated' x1_hat, x2_hat (recorded for the caller)",
                          choices=('measured', 'estimated'))

    def __post_init__(self) -> None:
        validate(self)
        if self.gamma_hat_min > self.gamma_hat_max:
            raise ConfigError(f'gamma_hat_min = {self.gamma_hat_min!r} exceeds gamma_hat_max = '
                              f'{self.gamma_hat_max!r}')
        if self.projection and not (self.gamma_hat_min <= self.gamma_hat0 <= self.gamma_hat_max):
            raise ConfigError(f'gamma_hat0 = {self.gamma_hat0!r} is outside the projection box '
                              f'[{self.gamma_hat_min!r}, {self.gamma_hat_max!r}]')
        if self.projection and self.eta_hat0 > self.eta_hat_max:
            raise ConfigError(f'eta_hat0 = {self.eta_hat0!r} exceeds eta_hat_max = '
                              f'{self.eta_hat_max!r}')


@functools.lru_cache(maxsize=64)
def compile_backstepping(cfg: BacksteppingConfig, sample_time_s: float) -> BacksteppingParams:
    """The kernels' parameters of ``cfg`` at sample time T."""
    return BacksteppingParams(
        float(cfg.c1), float(cfg.c2), float(cfg.c), float(cfg.lambda1), float(cfg.lambda2),
        K.LAW_PRINTED if cfg.law == 'printed' else K.LAW_PROOF, bool(cfg.projection),
        float(cfg.gamma_hat_min), float(cfg.gamma_hat_max), float(cfg.eta_hat_max),
        K.UPDATE_EXACT if cfg.integrator == 'exact' else K.UPDATE_EULER, float(sample_time_s))


def backstepping_init(cfg: BacksteppingConfig) -> BacksteppingState:
    """Initial estimates η̂(0), γ̂(0) (paper: 0.1, 0.1)."""
    return BacksteppingState(eta_hat=float(cfg.eta_hat0), gamma_hat=float(cfg.gamma_hat0))


def backstepping_command(cfg: BacksteppingConfig, state: BacksteppingState, phi_r: float,
                         phi_r_dot: float, phi_r_ddot: float, x1: float, x2: float,
                         f_hat: float, b0: float) -> BacksteppingOutput:
    """Fin command δz of eq. (25) (or its 'proof' variant) with errors (21)-(24); the kernel
    :func:`hsv_controller.kernels.backstepping_command` (T is not used by the command)."""
    return K.backstepping_command(compile_backstepping(cfg, 1.0), state, float(phi_r),
                                  float(phi_r_dot), float(phi_r_ddot), float(x1), float(x2),
                                  float(f_hat), float(b0))


def backstepping_update(cfg: BacksteppingConfig, state: BacksteppingState,
                        out: BacksteppingOutput, sample_time_s: float) -> BacksteppingState:
    """Advance η̂, γ̂ of eq. (26) over one sample with e2, ϑ of ``out`` held (the kernel)."""
    return K.backstepping_update(compile_backstepping(cfg, float(sample_time_s)), state, out)


def gamma_escape_time_s(gamma_hat0: float, lambda2: float, c: float, e2_radps: float,
                        vartheta_plus_eta_radps2: float) -> float:
    """Finite escape time t* = 1/(2 λ2 c e2² (ϑ + η̂) γ̂(0)²) of γ̂̇ = k γ̂³ with η̂ held (26)."""
    k = lambda2 * c * e2_radps * e2_radps * vartheta_plus_eta_radps2
    return math.inf if k <= 0.0 else 1.0 / (2.0 * k * gamma_hat0 * gamma_hat0)


def pack_backstepping(cfg: BacksteppingConfig, sample_time_s: float):
    """The law interface's parameter array (layout ``kernels.BS_*``)."""
    import numpy as np
    bp = compile_backstepping(cfg, sample_time_s)
    p = np.zeros(K.BS_ESTIMATED + 1)
    p[K.BS_C1], p[K.BS_C2], p[K.BS_C], p[K.BS_LAMBDA1], p[K.BS_LAMBDA2] = (
        bp.c1, bp.c2, bp.c, bp.lambda1, bp.lambda2)
    p[K.BS_LAW], p[K.BS_PROJECTION] = bp.law, float(bp.projection)
    p[K.BS_GAMMA_MIN], p[K.BS_GAMMA_MAX], p[K.BS_ETA_MAX] = (
        bp.gamma_hat_min, bp.gamma_hat_max, bp.eta_hat_max)
    p[K.BS_INTEGRATOR], p[K.BS_ESTIMATED] = bp.integrator, float(cfg.feedback == 'estimated')
    return p


def _init(cfg: BacksteppingConfig):
    s = backstepping_init(cfg)
    return [s.eta_hat, s.gamma_hat]          # order kernels.BS_ETA_HAT, BS_GAMMA_HAT


def describe(cfg: BacksteppingConfig) -> str:
    return (f'backstepping (eq. 25 {cfg.law}, feedback {cfg.feedback}, projection '
            f'{"on" if cfg.projection else "off"})')


LAW = ControlLaw(name='backstepping', config=BacksteppingConfig, step=K.backstepping_step,
                 internals=tuple(zip(BACKSTEPPING_FIELDS, _UNITS)), init=_init,
                 pack=pack_backstepping, describe=describe,
                 doc='adaptive backstepping with ESO, eqs. (21)-(26)')
