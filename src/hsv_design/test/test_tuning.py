"""GA re-tuning of the ADRC gains (hsv_design.tuning over the compiled tuning kernels).

Verifies: the state space of eqs. (4)-(6) and its exact ZOH discretisation; the cost's pieces
(closed-form ITAE of no response, saturation time at the saturation edge, the discrete
derivative stability limit, the diverged cost); the linear loop map against the loop itself;
a whole population's costs in one call equal the one-by-one costs; determinism (same seed and
budget, same result bit for bit on one machine, for tune_point and the CLI); the shipped tuned
table: how it was made, its stored costs, its stability, that tune_table reproduces it from its
stored models and from the current design schedule (within the optimiser's last generation: the
matrix exponential is scipy's, its last bits are the CPU's), and that its models are the
current schedule's.
"""

import math

import numpy as np
import pytest

from hsv_controller.gains import load_gain_table, shipped_table_path
from hsv_design.linearize import linear_coefficients
from hsv_design.trim import trim
from hsv_design.tuning import (
    DIVERGED_COST,
    PAPER_FEATURE_TIMES_S,
    PitchModel,
    TuningConfig,
    _loop_step,
    closed_loop_matrix,
    main,
    model_from_meta,
    plant_models,
    prepare,
    spectral_radius,
    step_metrics,
    table_costs,
    tune_point,
    tune_table,
    tuning_cost,
    tuning_costs,
)
from hsv_eso.eso import EsoState

T_S = 0.01
ROUNDING_TOL = 1e-12          # a handful of float operations
EXPM_TOL = 1e-12              # scipy expm of a 4x4 nilpotent-ish matrix: rounding only
STATE_SPACE_TOL = 1e-15       # a few products and sums of O(1) coefficients
# The stored costs are recomputed by the same float loop; a tolerance above pure rounding
# lets harmless reorderings in hsv_eso pass, while a changed model or observer does not.
STORED_COST_REL_TOL = 1e-6
# Linear loop map checked against the float loop on a small (unsaturated) state.
LINEARITY_REL_TOL = 1e-6
LINEARITY_ABS_TOL = 1e-12
# The design schedule (hsv_design) moved by ~1e-10 relative with the kernels' rewrite (measured
# a1..a6 of the shipped meta vs now: <= 2e-9 relative, on the tiny a5 at 150 s).
SCHEDULE_MOVE_REL_TOL = 1e-9
SCHEDULE_MOVE_ABS_TOL = 1e-12
# Re-tuning: Φ, Γ come from scipy's expm (BLAS, LAPACK), whose last bits depend on the CPU
# (OpenBLAS's SkylakeX, Haswell and Sandybridge kernels give three different Φ), and the costs
# then move by up to 3e-14 relative (measured). Differential evolution compares costs, and its
# last generations are near-ties (each point's population spans <= 1.2e-10 in kp, 1.4e-8 in kd,
# 3.4e-10 in cost, relative): a selection can flip and the winner moves inside that span.
# Measured with the costs perturbed on purpose: by 1e-13 relative the table moves by <= 3.3e-15
# (30 trials), by 1e-11 <= 3.5e-9, by 1e-10 <= 2.5e-8 (and the models' move of ~1e-10 with the
# kernels' rewrite moved it by 1.2e-10). A different seed moves it by 2e-2 (kd at 150 s); a
# different budget shows in nfev, compared exactly.
RETUNE_REL_TOL = 5e-8
# The shipped tuned gains: overshoot within the 5 % allowance plus 1 % slack, ITAE below 1 s².
SHIPPED_OVERSHOOT_LIMIT = 0.05 + 0.01
SHIPPED_ITAE_LIMIT_S2 = 1.0


@pytest.fixture(scope='module')
def design_model():
    """Winged cone at h = 33 528 m, V = 4590 m/s, level trim (docs/model.md, "Check values")."""
    tp = trim(33528.0, 4590.0, 0.0)
    return PitchModel.from_coefficients(linear_coefficients(33528.0, 4590.0, 0.0, tp.alpha_rad))


def test_state_space_and_exact_zoh():
    # double integrator (a1 = a2 = a5 = a6 = 0): Φ = [[1, T, 0], [0, 1, 0], [0, 0, 1]],
    # Γ = a4 [T²/2, T, 0]
    p = prepare(PitchModel(a1=0.0, a2=0.0, a4=2.0, a5=0.0, a6=0.0))
    assert np.allclose(p.phi, [1, T_S, 0, 0, 1, 0, 0, 0, 1], rtol=0, atol=EXPM_TOL)
    assert np.allclose(p.gam, [T_S ** 2, 2 * T_S, 0], rtol=0, atol=EXPM_TOL)
    # eqs. (4)-(6) with a3 = a7 = 0: rows [0 1 0], [a2, a1, −a2], [a6, 0, a5 − a6]
    a, b = PitchModel(a1=-0.1, a2=0.3, a4=2.8, a5=0.01, a6=0.04).state_space()
    assert np.array_equal(a, [[0, 1, 0], [0.3, -0.1, -0.3], [0.04, 0, 0.01 - 0.04]])
    assert np.array_equal(b, [0, 2.8, 0])
    # a3 term: Δφ̈ gains a3 (Δφ̇ − Δθ̇); a7 puts the fin into Δθ̇
    a, b = PitchModel(a1=-0.1, a2=0.3, a4=2.8, a5=0.01, a6=0.04, a3=0.5, a7=0.2).state_space()
    theta_dot = np.array([0.04, 0, -0.03])
    expected = np.array([0.3, -0.1, -0.3]) + 0.5 * (np.array([0, 1, 0]) - theta_dot)
    assert np.allclose(a[1], expected, atol=STATE_SPACE_TOL)
    assert np.allclose(b, [0, 2.8 - 0.5 * 0.2, 0.2], atol=STATE_SPACE_TOL)


def test_itae_of_no_response_is_closed_form(design_model):
    # kp = kd = 0 and f = 0 at trim: nothing moves, e ≡ step, ITAE = T² Σ k = T² N (N + 1)/2.
    m = step_metrics(prepare(design_model), 0.0, 0.0)
    n = 500
    assert m.itae_s2 == pytest.approx(T_S ** 2 * n * (n + 1) / 2, rel=ROUNDING_TOL)
    assert m.overshoot == -1.0 and m.saturation_s == 0.0 and not m.diverged


def test_saturation_time_counts_commands_beyond_the_limit(design_model):
    p = prepare(design_model)
    # The first command is kp·step/b0 (no f̂ yet, no rate): saturated iff kp > 30°·b0/1°.
    kp_edge = 30.0 * design_model.a4
    assert step_metrics(p, 0.99 * kp_edge, 13.0).saturation_s == 0.0
    assert step_metrics(p, 1.01 * kp_edge, 13.0).saturation_s >= T_S


def test_discrete_derivative_stability_limit(design_model):
    # With measured rate feedback the sampled loop loses stability near kd·T = 2
    # (the fast pole 1 − kd T of the sampled double integrator leaves the unit circle).
    p = prepare(design_model)
    assert spectral_radius(p, 30.0, 190.0) < 1.0
    assert spectral_radius(p, 30.0, 210.0) > 1.0
    assert tuning_cost(p, 30.0, 210.0) > 1.0        # saturated limit cycle, heavily penalised


def test_closed_loop_matrix_matches_the_float_loop(design_model):
    p = prepare(design_model)
    kp, kd = 60.0, 15.0
    a = closed_loop_matrix(p, kp, kd)
    z = np.array([1e-4, -2e-4, 3e-5, 5e-5, 1e-4, -1e-3, 2e-5, 1e-5])
    x1, x2, x3 = z[:3]
    eso = EsoState(z[3], z[4], z[5], z[7], z[6], 1)
    u = z[7]
    for _ in range(50):
        x1, x2, x3, eso, u, _cmd = _loop_step(p, kp, kd, 0.0, x1, x2, x3, eso, u, False)
        z = a @ z
    got = np.array([x1, x2, x3, eso.x1_hat_rad, eso.x2_hat_radps, eso.f_hat_radps2, eso.y_rad,
                    u])
    assert np.allclose(got, z, rtol=LINEARITY_REL_TOL, atol=LINEARITY_ABS_TOL)


def test_reproducible_with_small_budget(design_model):
    a = tune_point(design_model, seed=7, maxiter=3, popsize=4)
    b = tune_point(design_model, seed=7, maxiter=3, popsize=4)
    assert a == b                                   # bit for bit: one process, one BLAS
    assert a.nfev == (3 + 1) * 4 * 2                # tol = 0: exactly maxiter generations
    cfg = TuningConfig()
    assert cfg.kp_min <= a.kp <= cfg.kp_max and cfg.kd_min <= a.kd <= cfg.kd_max


def test_cli_reproducible_bit_for_bit(tmp_path):
    outs = []
    for name in ('a.yaml', 'b.yaml'):
        path = tmp_path / name
        assert main(['--out', str(path), '--seed', '3', '--maxiter', '2', '--popsize', '3']) == 0
        outs.append(load_gain_table(path))
    assert outs[0] == outs[1]
    assert outs[0].times_s == PAPER_FEATURE_TIMES_S
    assert len(outs[0].meta['points']) == len(PAPER_FEATURE_TIMES_S)


@pytest.fixture(scope='module')
def shipped():
    table = load_gain_table('tuned')
    models = [model_from_meta(pt) for pt in table.meta['points']]
    return table, models


def test_shipped_tuned_table_documents_how_it_was_made(shipped):
    table, _ = shipped
    text = shipped_table_path('tuned').read_text()
    for needle in ('hsv-tune-adrc', 'seed', 'Cost', 'bounds', 'UTC', 'differential_evolution'):
        assert needle in text
    assert table.meta['form'] == 'standard'
    assert table.times_s == PAPER_FEATURE_TIMES_S
    assert [pt['t_s'] for pt in table.meta['points']] == list(table.times_s)


def test_shipped_costs_recompute_and_beat_table_1(shipped):
    table, models = shipped
    tuned = table_costs(table, table.times_s, models)
    paper = table_costs(load_gain_table('paper'), table.times_s, models)
    for pt, jt, jp in zip(table.meta['points'], tuned, paper):
        assert jt == pytest.approx(pt['cost'], rel=STORED_COST_REL_TOL)
        assert jp == pytest.approx(pt['table1_cost'], rel=STORED_COST_REL_TOL)
        assert jt <= jp, f"t = {pt['t_s']} s: tuned cost {jt} above Table 1's {jp}"


def test_shipped_tuned_gains_are_stable(shipped):
    table, models = shipped
    for t, m in zip(table.times_s, models):
        kp, kd = table.at(t)
        p = prepare(m)
        assert spectral_radius(p, kp, kd) < 1.0
        metrics = step_metrics(p, kp, kd)
        assert not metrics.diverged and metrics.overshoot < SHIPPED_OVERSHOOT_LIMIT
        assert abs(metrics.itae_s2) < SHIPPED_ITAE_LIMIT_S2


def test_shipped_table_matches_current_plant_schedule(shipped):
    # A changed plant or schedule makes the shipped table stale: re-run hsv-tune-adrc.
    table, models = shipped
    times, now = plant_models()
    assert times == table.times_s
    for t, m_file, m_now in zip(table.times_s, models, now):
        for k in ('a1', 'a2', 'a4', 'a5', 'a6', 'a3', 'a7'):
            assert getattr(m_file, k) == pytest.approx(
                getattr(m_now, k), rel=SCHEDULE_MOVE_REL_TOL, abs=SCHEDULE_MOVE_ABS_TOL), \
                f't = {t} s, {k}'


def test_population_costs_equal_one_by_one_costs(design_model):
    p = prepare(design_model)
    rng = np.random.default_rng(4)
    kp = np.concatenate([rng.uniform(1.0, 400.0, 40), [30.0, 0.0]])
    kd = np.concatenate([rng.uniform(1.0, 150.0, 40), [210.0, 0.0]])
    together = tuning_costs(p, kp, kd)
    assert together.shape == kp.shape
    assert together.tolist() == [tuning_cost(p, a, b) for a, b in zip(kp, kd)]
    # the two appended gains: a saturated limit cycle (kd T > 2) and no response at all
    cfg = TuningConfig()
    m = step_metrics(p, kp[-1], kd[-1])
    assert together[-1] == m.itae_s2 + cfg.overshoot_weight_s2 * 0.0 + m.saturation_s


def test_a_diverged_response_costs_more_the_earlier_it_diverges(design_model):
    p = prepare(design_model)
    # Negative gains (outside the search box) push the pitch away: it leaves 100 steps.
    early, late = step_metrics(p, -50.0, 1.0), step_metrics(p, 1.0, -20.0)
    for kp, kd, m in ((-50.0, 1.0, early), (1.0, -20.0, late)):
        assert m.diverged and 0 < m.diverged_at < p.n_steps
        assert math.isinf(m.itae_s2) and math.isinf(m.overshoot)
        cost = tuning_cost(p, kp, kd)
        assert cost == DIVERGED_COST * (2.0 - m.diverged_at / p.n_steps)
        assert DIVERGED_COST < cost < 2 * DIVERGED_COST
    assert early.diverged_at < late.diverged_at
    assert tuning_cost(p, -50.0, 1.0) > tuning_cost(p, 1.0, -20.0)


def _largest_relative_difference(a, b):
    return max(abs(x / y - 1.0) for x, y in zip(a.kp + a.kd, b.kp + b.kd))


def test_shipped_table_is_reproduced_from_its_models(shipped):
    table, models = shipped
    meta = table.meta
    again, results = tune_table(table.times_s, models, seed=meta['seed'],
                                maxiter=meta['maxiter'], popsize=meta['popsize'])
    print(f'\nre-tuned from the stored models vs shipped: largest relative difference '
          f'{_largest_relative_difference(again, table):.1e}')
    assert again.times_s == table.times_s
    assert again.kp == pytest.approx(table.kp, rel=RETUNE_REL_TOL)
    assert again.kd == pytest.approx(table.kd, rel=RETUNE_REL_TOL)
    assert [r.nfev for r in results] == [pt['nfev'] for pt in meta['points']]


def test_shipped_table_is_reproduced_from_the_current_schedule(shipped):
    table, _ = shipped
    meta = table.meta
    times, models = plant_models()
    again, _ = tune_table(times, models, seed=meta['seed'], maxiter=meta['maxiter'],
                          popsize=meta['popsize'])
    print(f'\nre-tuned on the current schedule vs shipped: largest relative difference '
          f'{_largest_relative_difference(again, table):.1e}')
    assert again.kp == pytest.approx(table.kp, rel=RETUNE_REL_TOL)
    assert again.kd == pytest.approx(table.kd, rel=RETUNE_REL_TOL)
