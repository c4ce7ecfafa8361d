"""The compiled closed loop, the batch engine and the metrics kernel.

Verifies: the loop kernels equal their plain-Python ``.py_func``; the compiled loop gives, bit
for bit, what the nodes' cores give sample by sample (the node graph runs those cores); the
trace's columns are the contract's fields; the batch engine's metrics equal the offline
runner's exactly, whatever the number of threads and the order of the runs; the metrics of a
run read back from its bag equal the ones accumulated in the loop; the report of an offline run
is computed from its arrays.
"""
from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from hsv_bag.runbag import load_run
from hsv_bringup import loop as L
from hsv_bringup.metrics import (
    MetricsAcc,
    metrics_accumulate,
    metrics_from_acc,
    metrics_init,
    metrics_of_arrays,
    metrics_values,
)
from hsv_bringup.offline import run_data, run_trace, write_bag
from hsv_bringup.results import metrics_of
from hsv_bringup.scenario import load_scenario, node_configs
from hsv_controller.core import ControllerCore
from hsv_eso.core import EsoCore
from hsv_msgs_py import topics as T
from hsv_plant.core import PlantCore
from hsv_plant.vehicle import FIT_BOX
from hsv_reference.core import ReferenceCore

PY_FUNC_TOL = 1e-12       # the project's bound for compiled vs plain Python (we see 0.0)
DURATION_S = 20.0         # long enough to cross the first reference blend (t = 20 s)


def _same(a, b) -> bool:
    """Equal field by field as floats, NaN equal to NaN (the accumulators start with NaN)."""
    return str([float(x) for x in a]) == str([float(x) for x in b])


def _lp(name='disturbed', controller='backstepping', extra=()):
    s = load_scenario(name, [f'duration_s={DURATION_S}', *extra])
    c = node_configs(s, controller)
    return s, c, L.compile_loop(c.plant, c.reference, c.eso, c.controller)


def _trace(lp, k_stop=None):
    tr = L.new_trace(lp)
    ls, st = L.run_loop(lp, L.loop_init(lp), L.law_work(lp),
                        lp.final_step if k_stop is None else k_stop, tr,
                        np.zeros(0), 1)
    return ls, st, tr


@pytest.mark.parametrize('controller', ['backstepping', 'adrc', 'sliding_mode'])
def test_loop_step_equals_its_py_func(controller):
    _s, _c, lp = _lp(controller=controller, extra=['plant.pitch_noise_std_deg=0.01'])
    ls_c = ls_p = L.loop_init(lp)
    w_c, w_p = L.law_work(lp), L.law_work(lp)           # each its own law state
    tr_c = L.new_trace(lp)
    tr_p = np.zeros_like(tr_c)
    for _ in range(300):
        ls_c, st_c = L.loop_step(lp, ls_c, w_c, tr_c, np.zeros(0), 1)
        ls_p, st_p = L.loop_step.py_func(lp, ls_p, w_p, tr_p, np.zeros(0), 1)
        assert st_c == st_p == 0
    assert np.allclose(tr_c, tr_p, rtol=0.0, atol=PY_FUNC_TOL, equal_nan=True)
    assert np.array_equal(tr_c, tr_p, equal_nan=True)          # in fact bit for bit
    assert ls_c.plant == ls_p.plant and _same(ls_c.acc, ls_p.acc)


@pytest.mark.parametrize('controller', ['backstepping', 'adrc', 'sliding_mode'])
@pytest.mark.parametrize('extra', [(), ('plant.actuator_rate_limit_degps=20',),
                                   ('design.b0_source=live', 'eso.form=euler'),
                                   ('plant.pitch_noise_std_deg=0.02',
                                    'plant.rate_noise_std_degps=0.05', 'plant.noise_seed=4')])
def test_compiled_loop_equals_the_nodes_cores_sample_by_sample(controller, extra):
    """What the node graph computes (one core per node, called from Python) is, bit for bit,
    what the compiled loop computes: the graph's bag equals the offline bag."""
    _s, c, lp = _lp(controller=controller, extra=extra)
    _ls, st, tr = _trace(lp)
    assert st == 0
    plant, ref, eso, ctrl = (PlantCore(c.plant), ReferenceCore(c.reference), EsoCore(c.eso),
                             ControllerCore(c.controller))
    for k in range(lp.final_step + 1):
        t_ns = k * lp.sample_time_ns
        s = plant.outputs()
        r = ref.on_sample(t_ns)
        e = eso.on_sample(t_ns, s.pitch_measured_rad, s.pitch_rate_measured_radps,
                          s.fin_applied_rad, s.dynamic_pressure_pa)
        out = ctrl.on_sample(t_ns, *r, s.pitch_measured_rad, s.pitch_rate_measured_radps, *e)
        row = tr[k]
        assert tuple(row[L.TR_TRUE:L.TR_REFERENCE]) == tuple(getattr(s, f)
                                                            for f in T.TRUE_STATE_FIELDS)
        assert tuple(row[L.TR_REFERENCE:L.TR_ESTIMATE]) == tuple(r)
        assert tuple(row[L.TR_ESTIMATE:L.TR_FIN_CMD]) == tuple(e)
        assert row[L.TR_FIN_CMD] == out.fin_cmd_rad
        assert tuple(row[L.TR_INTERNALS:L.TR_INTERNALS + len(out.internals)]) == out.internals
        if k < lp.final_step:
            plant.apply(out.fin_cmd_rad)


def test_trace_columns_are_the_contracts_fields():
    assert L.TRUE_STATE_COLUMNS == T.TRUE_STATE_FIELDS
    assert L.ESTIMATE_COLUMNS == T.ESTIMATE_FIELDS
    cols = L.trace_columns(('a_rad', 'b_radps'))
    assert len(cols) == L.N_TRACE + 2 and cols[L.TR_INTERNALS:] == ('internals.a_rad',
                                                                    'internals.b_radps')
    assert cols[L.TR_FIN_CMD] == 'fin_cmd_rad'


def test_segments_give_the_same_run_as_one_call():
    _s, _c, lp = _lp()
    _ls, _st, whole = _trace(lp)
    tr = np.zeros_like(whole)
    ls, work = L.loop_init(lp), L.law_work(lp)
    while ls.next_k <= lp.final_step:
        ls, st = L.run_loop(lp, ls, work, ls.next_k + 333, tr, np.zeros(0), 1)
        assert st == 0
    assert np.array_equal(tr, whole)


def test_metrics_accumulated_in_the_loop_equal_the_metrics_of_the_bag(tmp_path):
    s = load_scenario('disturbed', [f'duration_s={DURATION_S}'])
    run = run_trace(s, 'adrc')
    write_bag(run, tmp_path / 'bag')
    assert metrics_of(load_run(tmp_path / 'bag')) == run.metrics       # exactly
    assert metrics_of(run_data(run)) == run.metrics                     # the report's arrays


@pytest.mark.parametrize('b0_source', ['schedule', 'live'])
def test_one_time_base_for_every_stamped_value(tmp_path, b0_source):
    """Sample k has one time, topics.seconds(k T_ns), in the plant, the reference, the ESO,
    the controller and the metrics: b0 on hsv/eso/estimate (the observer's, which also scores
    f) is the design's b0 at exactly the stamp's time (live: at the recorded q̄) bit for bit at
    every sample of a recorded 150 s run, and the law used the same (with the plant on k · T
    its b0 differed from the observer's in the last bit at 1300 of the 15 001 samples)."""
    from hsv_msgs_py.b0 import compile_b0
    from hsv_msgs_py.kernels import b0_radps2
    s = load_scenario('disturbed', [f'design.b0_source={b0_source}'])
    write_bag(run_trace(s, 'adrc'), tmp_path / 'bag')
    run = load_run(tmp_path / 'bag')
    assert len(run.t_s) == 15_001
    assert np.array_equal(run.t_s, [T.seconds(k * run.counts['sample_time_ns'])
                                    for k in range(15_001)])
    table = compile_b0(node_configs(s, 'adrc').eso.b0)
    want = np.array([b0_radps2(table, t, q) for t, q in
                     zip(run.t_s.tolist(), run.true_state['dynamic_pressure_pa'].tolist())])
    estimate_b0 = run.estimate['b0_radps2']
    assert np.array_equal(estimate_b0, want), (
        f'{int(np.sum(want != estimate_b0))} samples differ, the first at '
        f't = {run.t_s[np.argmax(want != estimate_b0)]!r} s')
    assert np.array_equal(run.internals['b0_radps2'], estimate_b0)


def test_metrics_kernels_equal_their_py_func():
    rng = np.random.default_rng(3)
    n = 500
    t = np.arange(n) * 0.01
    cols = [rng.standard_normal(n) * s for s in (0.01, 0.01, 0.3, 0.1, 0.1)]
    alpha = rng.uniform(-0.1, 0.2, n)
    mach = rng.uniform(11.0, 18.0, n)
    h = rng.uniform(27e3, 43e3, n)
    limit = 0.2
    a = metrics_of_arrays(t, *cols, limit, alpha, mach, h, FIT_BOX)
    b = metrics_of_arrays.py_func(t, *cols, limit, alpha, mach, h, FIT_BOX)
    assert _same(a, b)
    assert metrics_values(a, 0.01) == metrics_values.py_func(a, 0.01)
    acc = metrics_init()
    acc_p = metrics_init.py_func()
    assert _same(acc, acc_p)
    for k in (0, 1, 2):
        acc = metrics_accumulate(acc, t[k], cols[0][k], cols[1][k], 0.3, math.nan, 0.0, limit,
                                 alpha[k], mach[k], h[k], FIT_BOX)
        acc_p = metrics_accumulate.py_func(acc_p, t[k], cols[0][k], cols[1][k], 0.3, math.nan,
                                           0.0, limit, alpha[k], mach[k], h[k], FIT_BOX)
    assert _same(acc, acc_p)
    assert a.box_mask == 7 and not math.isnan(a.t_alpha_s)
    assert acc.saturated == 3                  # |0.3| beyond the 0.2 limit


def test_true_lumped_disturbance_is_omega_dot_minus_b0_fin_on_samples_and_arrays():
    """The metric's truth f = ω̇ − b0 δ (eqs. 7-8 as the ESO sees it): one kernel, the same
    floats compiled and as Python, a sample at a time (the loop) and on arrays (a bag)."""
    from hsv_bringup.metrics import recorded_lumped_disturbance, true_lumped_disturbance
    rng = np.random.default_rng(5)
    accel, fin, b0 = rng.normal(0.0, 0.2, 300), rng.uniform(-0.5, 0.5, 300), rng.uniform(1, 4, 300)
    f = true_lumped_disturbance(accel, fin, b0)
    assert np.array_equal(f, true_lumped_disturbance.py_func(accel, fin, b0))
    assert f.tolist() == [true_lumped_disturbance(a, d, b) for a, d, b in zip(accel, fin, b0)]
    assert f.tolist() == [a - b * d for a, d, b in zip(accel.tolist(), fin.tolist(), b0.tolist())]
    assert np.array_equal(recorded_lumped_disturbance(
        {'pitch_accel_radps2': accel, 'fin_applied_rad': fin}, {'b0_radps2': b0}), f)
    assert true_lumped_disturbance(0.3, 0.0, 2.8) == 0.3     # no fin: f is ω̇ itself


def test_with_the_live_nominal_b0_f_is_the_pitch_acceleration_without_the_fin():
    """Physics of the metric: C_M is affine in the fin with slope c_e, so b0 = a4 = q̄ S c̄ c_e
    / J_z of a nominal plant removes the whole fin moment, f = ω̇(δ = 0) (M_gz included)."""
    from hsv_bringup.metrics import true_lumped_disturbance
    from hsv_design.linearize import fin_effectiveness_radps2
    from hsv_plant.dynamics import PlantConfig, state_derivative
    from hsv_plant.simulator import PlantSimulator
    sim = PlantSimulator(PlantConfig(disturbance_amplitude_nm=1.5e6), 0.01,
                         (4590.0, 0.0, 0.0, math.radians(3.3), 33_528.0))
    for _ in range(50):
        sim.step(0.01)
    s = sim.sample()
    f = true_lumped_disturbance(s.pitch_accel_radps2, s.fin_applied_rad,
                                fin_effectiveness_radps2(s.dynamic_pressure_pa))
    no_fin = state_derivative(s.t_s, sim.state, 0.0, sim.params)[2]
    assert f == pytest.approx(no_fin, rel=1e-10, abs=1e-13)   # rounding of ω̇ only
    assert abs(s.pitch_accel_radps2 - no_fin) > 1e-3            # the fin moment was there


def test_metric_definitions_by_hand():
    """The sums of docs/metrics.md on a tiny run: e = (1°, −2°, 3°), fin = (0, 1°, 1°)."""
    d = math.radians
    t = np.array([0.0, 0.1, 0.2])
    e = np.array([d(1.0), d(-2.0), d(3.0)])
    fin = np.array([0.0, d(1.0), d(1.0)])
    acc = metrics_of_arrays(t, e, np.zeros(3), fin, np.array([0.1, 0.1, 0.1]),
                            np.zeros(3), d(1.0), np.zeros(3), np.full(3, 15.0),
                            np.full(3, 33e3), FIT_BOX)
    m = metrics_from_acc(acc, 0.1)
    assert m.rms_err_deg == pytest.approx(math.sqrt(14 / 3), rel=1e-14)
    assert m.max_err_deg == pytest.approx(3.0, rel=1e-14)
    assert m.iae_deg_s == pytest.approx(0.6, rel=1e-14)
    assert m.ise_deg2_s == pytest.approx(1.4, rel=1e-14)
    assert m.itae_deg_s2 == pytest.approx((0.1 * 2 + 0.2 * 3) * 0.1, rel=1e-14)
    assert m.energy_deg2_s == pytest.approx(0.2, rel=1e-14)
    assert m.fin_tv_deg == pytest.approx(1.0, rel=1e-14)
    assert m.sat_duty == pytest.approx(2 / 3, rel=1e-14)
    assert m.fhat_err_rms == pytest.approx(0.1, rel=1e-14)
    assert m.outside_fit_box == () and not m.failed and m.samples == 3


def test_batch_metrics_equal_the_offline_runners_exactly():
    runs = []
    for m, j, ctrl in ((0.8, 1.2, 'backstepping'), (1.2, 0.8, 'backstepping'),
                       (1.0, 1.0, 'backstepping')):
        s = load_scenario('disturbed', [f'duration_s={DURATION_S}', f'plant.mass_scale={m}',
                                        f'plant.inertia_scale={j}'])
        c = node_configs(s, ctrl)
        runs.append((run_trace(s, ctrl), L.compile_loop(c.plant, c.reference, c.eso,
                                                        c.controller)))
    lps = [lp for _r, lp in runs]
    accs, status, done, env = L.run_batch(L.batch_list(lps), 100, 21)
    assert list(status) == [0, 0, 0] and list(done) == [lp.final_step + 1 for lp in lps]
    for (run, lp), row, w in zip(runs, accs, env):
        m = metrics_from_acc(L.acc_of_row(row), T.seconds(lp.sample_time_ns))
        assert m == run.metrics
        # The decimated envelope holds each window's largest |e|; its maximum is max |e|.
        assert float(np.max(w)) == m.max_err_deg
    # Threads and run order change nothing.
    numba.set_num_threads(1)
    try:
        one = L.run_batch(L.batch_list(lps[::-1]), 100, 21)
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    assert np.array_equal(one[0][::-1], accs, equal_nan=True)
    assert np.array_equal(one[3][::-1], env)


def test_mixed_laws_in_one_batch():
    lps = [_lp(controller=c)[2] for c in ('backstepping', 'adrc')]
    accs, status, _done, _env = L.run_batch(L.batch_list(lps), 100, 0)
    for lp, row in zip(lps, accs):
        ls, _st, _tr = _trace(lp)
        assert _same(L.acc_of_row(row), ls.acc)
    assert list(status) == [0, 0]


def test_acc_rows_round_trip():
    acc = MetricsAcc(5, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 2, 0.5, 0.0, 0.04, 3, 0.01, math.nan,
                     0.02)
    row = np.zeros(L.N_ACC)
    L._acc_row(acc, row)
    assert _same(L.acc_of_row(row), acc)


LOOP_KERNELS_COMPARED = {'loop_step', 'loop_init', 'run_loop', '_acc_row', '_run_batch',
                         '_list_of', '_push', '_put', '_measured_row', '_true_state_row',
                         'first_law_flies', 'law_work'}


def _distinct(cls, start=0.25):
    """An instance of the NamedTuple ``cls`` whose every float field holds its own value."""
    hints = cls.__annotations__
    return cls(**{f: i if hints[f] in (int, 'int') else start + i
                  for i, f in enumerate(cls._fields)})


def test_the_trace_row_writers_write_each_topic_in_its_payload_order():
    """The writers loop_step inlines (one per topic) equal their py_func and put every value of
    the plant's sample in the column the contract names; a law's internals follow the fixed
    columns, as many as the law declares."""
    from hsv_plant.kernels import PlantSample

    s = _distinct(PlantSample)
    for writer, columns in ((L._measured_row, L.MEASURED_COLUMNS),
                            (L._true_state_row, L.TRUE_STATE_COLUMNS)):
        assert writer(s) == writer.py_func(s) == tuple(getattr(s, c) for c in columns)
    row_c, row_p = np.zeros(L.N_TRACE), np.zeros(L.N_TRACE)
    L._put(row_c, L.TR_REFERENCE, (1.0, 2.0, 3.0))
    L._put.py_func(row_p, L.TR_REFERENCE, (1.0, 2.0, 3.0))
    assert np.array_equal(row_c, row_p) and row_c.sum() == 6.0
    assert tuple(row_c[L.TR_REFERENCE:L.TR_ESTIMATE]) == (1.0, 2.0, 3.0)
    for law in ('backstepping', 'adrc', 'sliding_mode'):
        _s, _c, lp = _lp(controller=law, extra=['duration_s=0.05'])
        assert L.new_trace(lp).shape == (lp.final_step + 1, L.N_TRACE + lp.n_internals)
        with pytest.raises(ValueError, match='wrong number of columns'):
            L.run_loop(lp, L.loop_init(lp), L.law_work(lp), 1,
                       np.zeros((lp.final_step + 1, L.N_TRACE)),
                       np.zeros(0), 1)


def test_the_flying_law_alternates_at_each_switch_step():
    _s, _c, lp = _lp(extra=['duration_s=1.0'])
    assert all(L.first_law_flies(lp, k) and L.first_law_flies.py_func(lp, k) for k in range(3))
    lp = lp._replace(switch_steps=np.array([10, 20], dtype=np.int64))
    want = [k < 10 or k >= 20 for k in range(30)]
    assert [L.first_law_flies(lp, k) for k in range(30)] == want
    assert [L.first_law_flies.py_func(lp, k) for k in range(30)] == want


def test_every_loop_and_metrics_kernel_is_compared_with_its_py_func():
    from hsv_bringup import metrics as M
    from hsv_testing.kernels import kernels_of
    assert kernels_of(L) == LOOP_KERNELS_COMPARED
    assert kernels_of(M) == {'metrics_init', 'metrics_accumulate', 'metrics_values',
                             'metrics_of_arrays', 'true_lumped_disturbance'}
    # (test_metrics_kernels_equal_their_py_func)


def test_run_loop_run_batch_and_the_batch_list_equal_their_py_func():
    from hsv_testing.kernels import result_difference
    runs = [_lp(controller=c, extra=['duration_s=0.5', 'plant.pitch_noise_std_deg=0.01'])[2]
            for c in ('backstepping', 'adrc')]
    lp = runs[0]
    assert result_difference(L.loop_init(lp), L.loop_init.py_func(lp)) == 0.0
    assert result_difference(L.law_work(lp), L.law_work.py_func(lp)) == 0.0
    def run(kernel):
        tr, env = L.new_trace(lp), np.zeros(6)
        return kernel(lp, L.loop_init(lp), L.law_work(lp), lp.final_step, tr, env, 10), tr, env
    (ls_c, st_c), tr_c, env_c = run(L.run_loop)
    (ls_p, st_p), tr_p, env_p = run(L.run_loop.py_func)
    assert st_c == st_p == 0 and result_difference(ls_c, ls_p) == 0.0
    assert np.array_equal(tr_c, tr_p) and np.array_equal(env_c, env_p)
    row_c, row_p = np.zeros(L.N_ACC), np.zeros(L.N_ACC)
    L._acc_row(ls_c.acc, row_c)
    L._acc_row.py_func(ls_c.acc, row_p)
    assert np.array_equal(row_c, row_p, equal_nan=True)
    typed_c = L._list_of(runs[0])
    L._push(typed_c, runs[1])
    typed_p = L._list_of.py_func(runs[0])
    L._push.py_func(typed_p, runs[1])
    assert len(typed_c) == len(typed_p) == 2
    assert all(result_difference(a, b) == 0.0 for a, b in zip(typed_c, typed_p))
    batch_c = L.run_batch(typed_c, 10, 6)
    batch_p = L._run_batch.py_func(typed_c, 10, 6)
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(batch_c, batch_p))
