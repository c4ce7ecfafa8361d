"""The whole closed loop compiled: one sample (:func:`loop_step`), a run (:func:`run_loop`) and a
batch of runs over all cores (:func:`run_batch`), on the same kernels the nodes call.

Per sample k, in the loop's causal order (the node graph does exactly this, one process per
box): the plant's sample at t_k (:func:`hsv_plant.kernels.plant_sample`), the reference of t_k,
the ESO step with the fin applied over [t_k−1, t_k] and the b0 of that interval, the control
law (any law of :mod:`hsv_controller.law`: its kernel sits in a slot typed
``FunctionType(STEP_SIGNATURE)``, so this loop is compiled once for every law), the metrics,
and the plant's integration to t_k+1 with the command held
(:func:`hsv_plant.kernels.plant_step_from`, whose first RK4 stage reuses the sample's
:class:`~hsv_plant.kernels.Forces`: the same numbers as ``plant_step``). One time base:
sample k's time is t_k = seconds(k T_ns) (:func:`hsv_msgs_py.kernels.seconds`, the
contract's ``topics.seconds`` compiled) in the plant kernels, the reference, b0, the laws and
the metrics, exactly as every node computes it from the stamp.

:func:`compile_loop` (Python) turns node configurations into :class:`LoopParams`; a full trace
(the columns of :data:`TRACE_COLUMNS`, every value a bag message carries) feeds the bag writer
and the report; the batch engine keeps per-run metrics and a peak-preserving decimated error
trace (the largest |e| of each window) instead.

Speed (``scripts/bench.sh --only profile`` prints where a step goes): a run borrows its
arguments (:func:`hsv_msgs_py.kernels.borrowed`), so a step pays no reference counting for the
arrays it takes from them; what is left is the parts' own work, four fifths of it the plant's
RK4 and within that libm's exp, sin and sincos, whose results the kernels may not change.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange as numba_prange
from numba.extending import typeof_impl
from numba.typed import List

from hsv_bringup.metrics import (
    DEG_PER_RAD,
    MetricsAcc,
    metrics_accumulate,
    metrics_init,
    true_lumped_disturbance,
)
from hsv_controller.kernels import hand_overs_done
from hsv_controller.law import LawInputs
from hsv_eso import kernels as EK
from hsv_eso.kernels import EsoGains, EsoState
from hsv_msgs_py import topics as T
from hsv_msgs_py.kernels import B0Table, b0_radps2, borrowed, njit, seconds
from hsv_plant import kernels as PK
from hsv_plant.kernels import PlantParams, PlantState
from hsv_reference.kernels import ReferenceParams, reference_sample

# Status of a run (0 = ok): the plant's status bits, or the observer's shifted by 8, or the
# law's non-finite command.
STATUS_OK = 0
ESO_STATUS_SHIFT = 8
STATUS_LAW_NONFINITE = 1 << 16

# Trace columns (one row per sample), in the order of the bag messages' payloads.
MEASURED_COLUMNS = ('pitch_measured_rad', 'fin_applied_rad', 'pitch_rate_measured_radps',
                    'fin_rate_radps')                       # positions, then velocities
TRUE_STATE_COLUMNS = T.TRUE_STATE_FIELDS                   # the named vector's order
REFERENCE_COLUMNS = ('phi_r_rad', 'phi_r_dot_radps', 'phi_r_ddot_radps2')
ESTIMATE_COLUMNS = T.ESTIMATE_FIELDS
TR_MEASURED = 0
TR_TRUE = TR_MEASURED + len(MEASURED_COLUMNS)
TR_REFERENCE = TR_TRUE + len(TRUE_STATE_COLUMNS)
TR_ESTIMATE = TR_REFERENCE + len(REFERENCE_COLUMNS)
TR_FIN_CMD = TR_ESTIMATE + len(ESTIMATE_COLUMNS)
TR_INTERNALS = TR_FIN_CMD + 1
N_TRACE = TR_INTERNALS         # the columns before the law's internals (one per internal)


def trace_columns(internals: tuple[str, ...]) -> tuple[str, ...]:
    """The trace's columns for a law with these internals."""
    return (tuple(f'measured.{c}' for c in MEASURED_COLUMNS)
            + tuple(f'true.{c}' for c in TRUE_STATE_COLUMNS)
            + tuple(f'reference.{c}' for c in REFERENCE_COLUMNS)
            + tuple(f'estimate.{c}' for c in ESTIMATE_COLUMNS) + ('fin_cmd_rad',)
            + tuple(f'internals.{n}' for n in internals))


class LoopParams(NamedTuple):
    """Everything one run of the compiled loop reads (built by :func:`compile_loop`)."""

    plant: PlantParams
    b0: B0Table
    reference: ReferenceParams
    eso: EsoGains
    eso_init_mode: int
    x1_hat0_rad: float
    x2_hat0_radps: float
    f_hat0_radps2: float
    law: object                   # LawSlot: the law's kernel, FunctionType(STEP_SIGNATURE)
    law_params: np.ndarray        # the law's parameter array
    law_state0: np.ndarray        # the law's initial state (copied per run)
    n_internals: int              # trace columns of the law's internals (both laws' with
                                  # hand-overs: the first law's, then the standby's)
    standby: object               # hand-overs: the other law (LawSlot), on standby at t = 0
    standby_params: np.ndarray
    standby_state0: np.ndarray
    n_standby_internals: int      # 0: no hand-over (the standby is never called)
    switch_steps: np.ndarray      # int64 samples at which the flying law changes (increasing)
    initial: PlantState
    final_step: int
    sample_time_ns: int
    noise: np.ndarray             # (final_step + 1, 2) pitch [rad], rate [rad/s]; or (0, 2)
    box: tuple                    # fit box (α_lo, α_hi, M_lo, M_hi, h_lo, h_hi)


def _kind(value):
    """What numba's type of ``value`` depends on: an array's ndim, dtype and flags, a tuple's
    class and items' kinds, any other value's class."""
    if isinstance(value, np.ndarray):
        f = value.flags
        return value.ndim, value.dtype.str, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned
    if isinstance(value, tuple):
        return type(value), tuple(_kind(v) for v in value)
    return type(value)


_LOOP_PARAMS_TYPES: dict = {}


@typeof_impl.register(LoopParams)
def _typeof_loop_params(value, context):
    """numba's type of a :class:`LoopParams`, computed once per kind (:func:`_kind`) and then
    looked up: numba types a NamedTuple field by field in Python (0.5-0.8 ms for these ~90
    leaves, a tenth of a run's kernel time), at every call from Python and every append to a
    typed list; the lookup is 20 times cheaper."""
    key = _kind(value)
    ty = _LOOP_PARAMS_TYPES.get(key)
    if ty is None:
        ty = _LOOP_PARAMS_TYPES[key] = typeof_impl.dispatch(tuple)(value, context)
    return ty


class LoopState(NamedTuple):
    """What a sample hands to the next (plain numbers only: rebuilt every sample, so it holds
    no array, whose reference counting would cost every step)."""

    next_k: int                   # the next sample to compute (final_step + 1: done)
    plant: PlantState
    eso: EsoState
    b0_prev: float                # b0 of the interval [t_k−1, t_k]
    acc: MetricsAcc


class LawWork(NamedTuple):
    """The laws' arrays of one run, updated in place by their kernels."""

    law_state: np.ndarray         # the law's state
    internals: np.ndarray         # the law's internals of the last sample (written by it)
    standby_state: np.ndarray     # the same for the other law of the hand-overs
    standby_internals: np.ndarray


@njit
def loop_init(lp):
    """The loop before sample 0."""
    eso = EsoState(0.0, 0.0, 0.0, 0.0, 0.0, 0)
    return LoopState(0, lp.initial, eso, 0.0, metrics_init())


@njit
def law_work(lp):
    """Fresh law arrays of a run: copies of the initial states, zeroed internals."""
    n_first = lp.n_internals - lp.n_standby_internals
    return LawWork(lp.law_state0.copy(), np.zeros(n_first), lp.standby_state0.copy(),
                   np.zeros(lp.n_standby_internals))


@njit(inline='always')
def first_law_flies(lp, k):
    """True when the run's own law flies sample k (it alternates at each switch step)."""
    return hand_overs_done(lp.switch_steps, k) % 2 == 0


# -- the trace row of a sample: one writer per topic, each in its message's payload order ---
@njit(inline='always')
def _put(row, first, values):
    """``row[first:first + len(values)] = values`` for a tuple of floats."""
    for j in range(len(values)):
        row[first + j] = values[j]


@njit(inline='always')
def _measured_row(s):
    """``hsv/measured``: positions (pitch, applied fin), then velocities (rate, fin rate)."""
    return s.pitch_measured_rad, s.fin_applied_rad, s.pitch_rate_measured_radps, s.fin_rate_radps


@njit(inline='always')
def _true_state_row(s):
    """``hsv/true_state``: the plant sample in the order of ``TRUE_STATE_FIELDS``."""
    return (s.speed_mps, s.flight_path_rad, s.altitude_m, s.pitch_rate_radps, s.pitch_rad,
            s.alpha_rad, s.dynamic_pressure_pa, s.mach, s.disturbance_moment_nm,
            s.pitch_accel_radps2, s.fin_applied_rad)


@njit(inline='always')
def loop_step(lp, ls, work, trace, env, env_every):
    """Sample ``ls.next_k`` of the loop; returns (new state, status). Writes the sample's row
    of ``trace`` (if it has rows) and folds |e| into ``env`` (if it has windows)."""
    k = ls.next_k
    t_stamp = seconds(k * lp.sample_time_ns)
    if lp.noise.shape[0] > 0:
        noise_pitch, noise_rate = lp.noise[k, 0], lp.noise[k, 1]
    else:
        noise_pitch, noise_rate = 0.0, 0.0
    s, status, forces = PK.plant_sample_forces(lp.plant, ls.plant, noise_pitch, noise_rate)
    if status != PK.STATUS_OK:
        return ls, status
    phi_r, phi_r_dot, phi_r_ddot = reference_sample(lp.reference, t_stamp)
    b0 = b0_radps2(lp.b0, t_stamp, s.dynamic_pressure_pa)
    if k == 0:
        eso = EK.eso_init(lp.eso_init_mode, lp.x1_hat0_rad, lp.x2_hat0_radps, lp.f_hat0_radps2,
                          s.pitch_measured_rad, s.pitch_rate_measured_radps)
    else:
        eso, est = EK.eso_step(lp.eso, ls.eso, s.pitch_measured_rad, s.fin_applied_rad,
                               ls.b0_prev)
        if est != EK.STATUS_OK:
            return ls, est << ESO_STATUS_SHIFT
    u = LawInputs(t_stamp, phi_r, phi_r_dot, phi_r_ddot, s.pitch_measured_rad,
                  s.pitch_rate_measured_radps, eso.x1_hat_rad, eso.x2_hat_radps, eso.f_hat_radps2,
                  b0, seconds(lp.sample_time_ns))
    fin = lp.law(lp.law_params, work.law_state, u, work.internals)
    first = True
    if lp.n_standby_internals > 0:           # hand-overs: both laws run, one of them flies
        fin_standby = lp.standby(lp.standby_params, work.standby_state, u,
                                 work.standby_internals)
        first = first_law_flies(lp, k)
        if not first:
            fin = fin_standby
    if not np.isfinite(fin):
        return ls, STATUS_LAW_NONFINITE
    acc = metrics_accumulate(ls.acc, t_stamp, phi_r, s.pitch_rad, s.fin_applied_rad,
                             eso.f_hat_radps2,
                             true_lumped_disturbance(s.pitch_accel_radps2, s.fin_applied_rad, b0),
                             lp.plant.fin_limit_rad, s.alpha_rad, s.mach, s.altitude_m, lp.box)
    if env.shape[0] > 0:
        w = k // env_every
        e = abs(phi_r - s.pitch_rad) * DEG_PER_RAD
        if e > env[w] or np.isnan(e):
            env[w] = e
    if trace.shape[0] > 0:                    # (its width is checked by run_loop)
        r = trace[k]
        n_first = work.internals.shape[0]
        for j in range(n_first):              # the law on standby's columns are NaN
            r[TR_INTERNALS + j] = work.internals[j] if first else np.nan
        for j in range(lp.n_standby_internals):
            r[TR_INTERNALS + n_first + j] = np.nan if first else work.standby_internals[j]
        _put(r, TR_MEASURED, _measured_row(s))
        _put(r, TR_TRUE, _true_state_row(s))
        _put(r, TR_REFERENCE, (phi_r, phi_r_dot, phi_r_ddot))
        _put(r, TR_ESTIMATE, (eso.x1_hat_rad, eso.x2_hat_radps, eso.f_hat_radps2, b0))
        r[TR_FIN_CMD] = fin
    plant = ls.plant
    if k < lp.final_step:
        plant, status = PK.plant_step_from(lp.plant, plant, fin, forces, True)
        if status != PK.STATUS_OK:
            return LoopState(k + 1, ls.plant, eso, b0, acc), status
    return LoopState(k + 1, plant, eso, b0, acc), STATUS_OK


def new_trace(lp: LoopParams, rows: int | None = None) -> np.ndarray:
    """A zeroed trace for ``lp``'s law: ``rows`` (default the run's samples) by
    ``N_TRACE + n_internals`` (a narrower array is refused by the loop)."""
    return np.zeros((lp.final_step + 1 if rows is None else rows, N_TRACE + lp.n_internals))


@njit
def run_loop(lp, ls, work, k_stop, trace, env, env_every):
    """Samples ``ls.next_k`` .. min(k_stop, final_step) of the run with the law arrays
    ``work`` (:func:`law_work`); (state, status). On a non-zero status the state's ``next_k``
    is the sample that failed (its row is not complete) or the one after the sample whose
    plant step failed."""
    if trace.shape[0] > 0 and trace.shape[1] != N_TRACE + lp.n_internals:
        raise ValueError('the trace has the wrong number of columns (use new_trace)')
    last = min(k_stop, lp.final_step)
    # The steps take their arrays from borrowed views (no reference counting: the arguments
    # hold them for the run).
    lp_b, work_b, trace_b, env_b = borrowed(lp), borrowed(work), borrowed(trace), borrowed(env)
    while ls.next_k <= last:
        new, status = loop_step(lp_b, ls, work_b, trace_b, env_b, env_every)
        if status != STATUS_OK:
            return new, status
        ls = new
    return ls, STATUS_OK


N_ACC = len(MetricsAcc._fields)


@njit
def _acc_row(acc, row):
    row[0] = acc.n
    row[1], row[2], row[3], row[4] = (acc.sum_e2_deg2, acc.max_abs_e_deg, acc.sum_abs_e_deg,
                                      acc.sum_t_abs_e_deg_s)
    row[5], row[6], row[7], row[8] = acc.sum_fin2_deg2, acc.tv_deg, acc.prev_fin_deg, acc.saturated
    row[9], row[10], row[11], row[12] = acc.sum_ferr2, acc.t_first_s, acc.t_last_s, acc.box_mask
    row[13], row[14], row[15] = acc.t_alpha_s, acc.t_mach_s, acc.t_altitude_s


def acc_of_row(row: np.ndarray) -> MetricsAcc:
    """The accumulator back from a row of :func:`run_batch`'s output."""
    ints = {0, 8, 12}
    return MetricsAcc(*(int(v) if i in ints else float(v) for i, v in enumerate(row)))


def run_batch(lps, env_every: int, n_windows: int):
    """Every run of the typed list ``lps`` (:func:`batch_list`) over all cores: per run the
    metrics accumulator (rows of N_ACC floats), the status, the samples done, and the largest
    |e| [deg] of each window of ``env_every`` samples (n_windows columns). The threads take
    one run at a time (numba's parallel chunk size 1, instead of an equal share each): runs
    differ in cost (one that breaks down ends early) and the cores may be shared, so a thread
    that finishes early takes the next run rather than waiting for the others."""
    import numba
    with numba.parallel_chunksize(1):
        return _run_batch(lps, env_every, n_windows)


@njit(parallel=True)
def _run_batch(lps, env_every, n_windows):
    """:func:`run_batch`'s kernel (numba.prange over runs)."""
    n = len(lps)
    accs = np.zeros((n, N_ACC))
    status = np.zeros(n, dtype=np.int64)
    done = np.zeros(n, dtype=np.int64)
    env = np.zeros((n, n_windows))
    no_trace = np.zeros((0, N_TRACE))
    for i in numba_prange(n):
        lp = lps[np.int64(i)]   # prange counts in uint64; typed lists index in int64
        ls, st = run_loop(lp, loop_init(lp), law_work(lp), lp.final_step, no_trace, env[i],
                          env_every)
        _acc_row(ls.acc, accs[i])
        status[i] = st
        done[i] = ls.next_k
    return accs, status, done, env


@njit
def _list_of(lp):
    out = List()
    out.append(lp)
    return out


@njit
def _push(lst, lp):
    lst.append(lp)


def batch_list(lps):
    """The ``numba.typed.List`` of :class:`LoopParams` that :func:`run_batch` takes. Built by
    two cached kernels: a typed list filled from Python compiles its methods in every process
    (0.5 s here), these load from the cache (0.02 s for 200 runs)."""
    lps = list(lps)
    if not lps:
        return List()
    out = _list_of(lps[0])
    for lp in lps[1:]:
        _push(out, lp)
    return out


# ---------------------------------------------------------------------------------------------
# Python: configuration -> LoopParams


def compile_run(cfgs) -> LoopParams:
    """:class:`LoopParams` of a run's :class:`~hsv_bringup.scenario.NodeConfigs`."""
    return compile_loop(cfgs.plant, cfgs.reference, cfgs.eso, cfgs.controller, cfgs.standby)


def compile_loop(plant_cfg, reference_cfg, eso_cfg, controller_cfg,
                 standby_cfg=None) -> LoopParams:
    """:class:`LoopParams` of one run from the nodes' configurations (the same ones the node
    graph gets as ROS parameters, the plant's initial state included), so both run the same
    numbers. ``standby_cfg``: the other law's controller of a run with hand-overs."""
    from hsv_controller.core import law_of, switch_step
    from hsv_controller.registry import law_slot
    from hsv_eso.eso import eso_gains, init_code
    from hsv_msgs_py.b0 import compile_b0
    from hsv_plant.dynamics import compile_plant
    from hsv_plant.simulator import initial_plant_state, predraw_noise
    from hsv_plant.vehicle import FIT_BOX
    from hsv_reference.profiles import make_profile

    period_ns = T.sample_time_ns(plant_cfg.sample_rate_hz)
    dt = T.seconds(period_ns)
    final = T.final_step(plant_cfg.duration_s, period_ns)
    plant = compile_plant(plant_cfg.plant, dt)
    initial = initial_plant_state(plant_cfg.plant, plant_cfg.initial)
    law, law_cfg = law_of(controller_cfg)
    law_params, law_state0 = law.arrays(law_cfg, dt)
    if standby_cfg is None:                  # never called: any well-typed slot will do
        standby, standby_params, standby_state0, n_standby = law_slot(controller_cfg.law), \
            np.zeros(0), np.zeros(0), 0
        switch_steps = np.zeros(0, dtype=np.int64)
    else:
        other, other_cfg = law_of(standby_cfg)
        standby = law_slot(standby_cfg.law)
        standby_params, standby_state0 = other.arrays(other_cfg, dt)
        n_standby = len(other.internals)
        switch_steps = np.array([switch_step(t, period_ns) for t in controller_cfg.switch_at_s],
                                dtype=np.int64)
    noise = predraw_noise(plant_cfg.plant, final + 1) if (
        plant_cfg.plant.pitch_noise_std_deg > 0 or plant_cfg.plant.rate_noise_std_degps > 0
    ) else np.zeros((0, 2))
    x1, x2, x3 = (float(v) for v in eso_cfg.eso.x_hat0)
    return LoopParams(
        plant=plant, b0=compile_b0(eso_cfg.b0),
        reference=make_profile(reference_cfg.reference, reference_cfg.initial_pitch_rad).params,
        eso=eso_gains(eso_cfg.eso, dt), eso_init_mode=init_code(eso_cfg.eso), x1_hat0_rad=x1,
        x2_hat0_radps=x2, f_hat0_radps2=x3,
        law=law_slot(controller_cfg.law), law_params=law_params, law_state0=law_state0,
        n_internals=len(law.internals) + n_standby, standby=standby,
        standby_params=standby_params, standby_state0=standby_state0,
        n_standby_internals=n_standby, switch_steps=switch_steps, initial=initial,
        final_step=int(final),
        sample_time_ns=int(period_ns), noise=noise, box=tuple(float(v) for v in FIT_BOX))
