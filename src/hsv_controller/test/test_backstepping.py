"""Adaptive backstepping law (21)-(25) and update laws (26) (hsv_controller.backstepping).

Verifies: the paper's default gains; the command against hand computation for both laws
('printed', 'proof') and where they differ; signs; the exact and Euler updates against hand
numbers; the finite escape time of γ̂ without projection (and Euler's lag), the projection box
(including an escape inside one sample, clipped, and η̂ reaching its bound inside a sample);
η̂'s exact linear growth; the Python face is the kernels with the compiled parameters;
configuration errors.
"""
import dataclasses
import math

import pytest

from hsv_controller import kernels as K
from hsv_controller.backstepping import (
    BacksteppingConfig,
    BacksteppingState,
    backstepping_command,
    backstepping_init,
    backstepping_update,
    compile_backstepping,
    gamma_escape_time_s,
)
from hsv_msgs_py.config import ConfigError, from_mapping

# Arithmetic of a few float operations: only rounding separates code from hand computation.
ROUNDING_TOL = 1e-12
B0 = 2.8166          # a4 at the winged-cone design point [1/s²] (docs/model.md, "Check values")
T_S = 0.01           # the paper's 100 Hz sample
# Closed forms (escape time, γ̂ at a sample instant) against the per-sample recursion: the
# exact update reproduces them up to the rounding accumulated over a few hundred samples.
CLOSED_FORM_REL_TOL = 1e-9
# η̂ summed here and inside the kernel over 500 samples: rounding of the sum only.
SUM_REL_TOL = 1e-12


def _hand_values(cfg, state, phi_r, phi_r_dot, phi_r_ddot, x1, x2, f_hat, b0, proof):
    e1 = phi_r - x1
    chi1 = cfg.c1 * e1 + phi_r_dot
    e2 = chi1 - x2
    chi1_dot = -cfg.c1 ** 2 * e1 + cfg.c1 * e2 + phi_r_ddot
    d = chi1_dot - f_hat
    factor = abs(d) if proof else d
    delta = cfg.c / b0 * state.gamma_hat * (factor + state.eta_hat) * e2 + cfg.c2 / b0 * e2
    return e1, chi1, e2, chi1_dot, delta


def test_defaults_are_the_papers_gains():
    cfg = BacksteppingConfig()
    assert (cfg.c1, cfg.c2, cfg.c, cfg.lambda1, cfg.lambda2) == (10.0, 20.0, 3.0, 0.1, 0.1)
    assert (cfg.gamma_hat0, cfg.eta_hat0) == (0.1, 0.1)
    assert cfg.law == 'printed' and cfg.projection and cfg.feedback == 'measured'
    assert backstepping_init(cfg) == BacksteppingState(eta_hat=0.1, gamma_hat=0.1)
    # Theorem 5 needs 1/(4 c1) < eta_hat(0): 0.025 < 0.1 with the paper's values.
    assert 1.0 / (4.0 * cfg.c1) < cfg.eta_hat0


@pytest.mark.parametrize('law', ['printed', 'proof'])
def test_command_matches_hand_computation(law):
    # Worked by hand: e1 = 0.02, chi1 = 10*0.02 + 0.01 = 0.21, e2 = 0.21 - 0.05 = 0.16,
    # chi1_dot = -100*0.02 + 10*0.16 + 0.003 = -0.397, chi1_dot - f_hat = -0.397 - 0.2 = -0.597.
    cfg = BacksteppingConfig(law=law)
    state = BacksteppingState(eta_hat=0.3, gamma_hat=0.5)
    args = (0.05, 0.01, 0.003, 0.03, 0.05, 0.2, B0)
    out = backstepping_command(cfg, state, *args)
    assert out.e1_rad == pytest.approx(0.02, abs=ROUNDING_TOL)
    assert out.chi1_radps == pytest.approx(0.21, abs=ROUNDING_TOL)
    assert out.e2_radps == pytest.approx(0.16, abs=ROUNDING_TOL)
    assert out.chi1_dot_radps2 == pytest.approx(-0.397, abs=ROUNDING_TOL)
    assert out.vartheta_radps2 == pytest.approx(0.597, abs=ROUNDING_TOL)
    factor = 0.597 if law == 'proof' else -0.597
    expected = 3.0 / B0 * 0.5 * (factor + 0.3) * 0.16 + 20.0 / B0 * 0.16
    assert out.fin_cmd_rad == pytest.approx(expected, abs=ROUNDING_TOL)
    assert out.adaptive_rad + out.linear_rad == pytest.approx(out.fin_cmd_rad, abs=ROUNDING_TOL)
    hand = _hand_values(cfg, state, *args, proof=(law == 'proof'))
    assert out.fin_cmd_rad == pytest.approx(hand[-1], abs=ROUNDING_TOL)


def test_printed_and_proof_differ_exactly_when_chi1_dot_minus_f_hat_negative():
    printed = BacksteppingConfig(law='printed')
    proof = BacksteppingConfig(law='proof')
    state = BacksteppingState(eta_hat=0.2, gamma_hat=0.7)
    cases = 0
    for f_hat in (-1.0, -0.3, 0.0, 0.25, 0.8, 2.0):
        for x2 in (-0.1, 0.0, 0.07):
            args = (0.04, 0.0, 0.0, 0.01, x2, f_hat, B0)
            a = backstepping_command(printed, state, *args)
            b = backstepping_command(proof, state, *args)
            d = a.chi1_dot_radps2 - f_hat
            if d < 0.0 and a.e2_radps != 0.0:
                assert a.fin_cmd_rad != b.fin_cmd_rad
                # the difference is exactly (c/a4) γ̂ (|d| − d) e2 = (c/a4) γ̂ 2|d| e2
                assert b.fin_cmd_rad - a.fin_cmd_rad == pytest.approx(
                    3.0 / B0 * 0.7 * 2.0 * abs(d) * a.e2_radps, abs=ROUNDING_TOL)
                cases += 1
            else:
                assert a.fin_cmd_rad == b.fin_cmd_rad
    assert cases >= 3


@pytest.mark.parametrize('law', ['printed', 'proof'])
def test_positive_pitch_error_commands_nose_up(law):
    cfg = BacksteppingConfig(law=law)
    state = backstepping_init(cfg)
    for e1 in (1e-4, 0.01, 0.1):
        out = backstepping_command(cfg, state, e1, 0.0, 0.0, 0.0, 0.0, 0.0, B0)
        assert out.e1_rad > 0 and out.e2_radps > 0 and out.fin_cmd_rad > 0
        neg = backstepping_command(cfg, state, -e1, 0.0, 0.0, 0.0, 0.0, 0.0, B0)
        assert neg.fin_cmd_rad == pytest.approx(-out.fin_cmd_rad, abs=ROUNDING_TOL)


def test_rate_error_sign():
    # pitching up faster than the reference (x2 > phi_r_dot) -> e2 < 0 -> nose-down command
    cfg = BacksteppingConfig()
    out = backstepping_command(cfg, backstepping_init(cfg), 0.0, 0.0, 0.0, 0.0, 0.05, 0.0, B0)
    assert out.e2_radps < 0 and out.fin_cmd_rad < 0


def test_update_one_step_hand_numbers():
    # With e2 held, eta_hat grows by λ1 c e2² T; gamma_hat follows the closed form.
    cfg = BacksteppingConfig(projection=False)
    state = BacksteppingState(eta_hat=0.3, gamma_hat=0.5)
    out = backstepping_command(cfg, state, 0.05, 0.01, 0.003, 0.03, 0.05, 0.2, B0)
    new = backstepping_update(cfg, state, out, T_S)
    e2, th = 0.16, 0.597
    rate = 0.1 * 3.0 * e2 ** 2
    assert new.eta_hat == pytest.approx(0.3 + rate * T_S, abs=ROUNDING_TOL)
    big_k = 0.1 * 3.0 * e2 ** 2 * (th * T_S + 0.3 * T_S + 0.5 * rate * T_S ** 2)
    assert new.gamma_hat == pytest.approx(0.5 / math.sqrt(1 - 2 * 0.25 * big_k),
                                          abs=ROUNDING_TOL)
    # forward Euler agrees to first order over one sample
    euler = backstepping_update(dataclasses.replace(cfg, integrator='euler'), state, out, T_S)
    assert euler.eta_hat == pytest.approx(new.eta_hat, abs=ROUNDING_TOL)
    assert euler.gamma_hat == pytest.approx(
        0.5 + T_S * 0.1 * 3.0 * e2 ** 2 * 0.125 * (th + 0.3), abs=ROUNDING_TOL)
    assert euler.gamma_hat < new.gamma_hat       # Euler under-shoots a convex growth


def _run_constant_e2(cfg, n_steps, e1):
    """Loop with x1, x2 frozen so e2, chi1_dot - f_hat stay constant; returns the gammas."""
    state = backstepping_init(cfg)
    gammas = []
    for _ in range(n_steps):
        out = backstepping_command(cfg, state, e1, 0.0, 0.0, 0.0, 0.0, 0.0, B0)
        state = backstepping_update(cfg, state, out, T_S)
        gammas.append(state.gamma_hat)
    return out, state, gammas


# Escape scenario: e1 = 0.2 rad frozen -> e2 = c1 e1 = 2 rad/s, ϑ = |−c1² e1 + c1 e2| = 0;
# γ̂(0) = 1, λ2 = 0.1, c = 3, η̂ = 0.1 held (λ1 = 0): k = 0.12, t* = 1/(2 k γ̂(0)²) = 4.17 s.
ESCAPE_E1_RAD = 0.2
# The exact per-sample solution escapes in the sample that contains t*: one sample of slack.
ESCAPE_TOL_S = T_S
# Euler of γ̇ = kγ³ lags the true escape; at k γ(0)² T = 1.2e-3 the lag stays well under 10 %.
EULER_ESCAPE_REL_TOL = 0.10


def test_gamma_escapes_in_finite_time_without_projection():
    cfg = BacksteppingConfig(projection=False, lambda1=0.0, lambda2=0.1, gamma_hat0=1.0)
    out0 = backstepping_command(cfg, backstepping_init(cfg), ESCAPE_E1_RAD, 0.0, 0.0, 0.0, 0.0,
                                0.0, B0)
    e2 = out0.e2_radps
    vartheta = out0.vartheta_radps2
    assert e2 == pytest.approx(2.0, abs=ROUNDING_TOL) and vartheta < ROUNDING_TOL
    t_star = gamma_escape_time_s(1.0, 0.1, 3.0, e2, vartheta + 0.1)
    assert t_star == pytest.approx(1.0 / (2 * 0.1 * 3.0 * 4.0 * 0.1 * 1.0), rel=CLOSED_FORM_REL_TOL)
    n = int(1.5 * t_star / T_S)
    _, _, gammas = _run_constant_e2(cfg, n, ESCAPE_E1_RAD)
    k_escape = next(i for i, g in enumerate(gammas) if math.isinf(g))
    t_escape = (k_escape + 1) * T_S                      # end of the sample that escaped
    assert abs(t_escape - t_star) <= ESCAPE_TOL_S
    assert all(math.isfinite(g) for g in gammas[:k_escape])
    # the closed form is the exact solution at the sample instants before the escape
    k_half = int(0.5 * t_star / T_S)
    t_half = (k_half + 1) * T_S
    assert gammas[k_half] == pytest.approx(1.0 / math.sqrt(1 - t_half / t_star),
                                          rel=CLOSED_FORM_REL_TOL)

    euler = dataclasses.replace(cfg, integrator='euler')
    _, _, g_euler = _run_constant_e2(euler, n, ESCAPE_E1_RAD)
    k_big = next(i for i, g in enumerate(g_euler) if not g < 1e6)   # "huge": 1e6 × γ̂(0)
    t_big = (k_big + 1) * T_S
    assert t_star <= t_big <= t_star * (1 + EULER_ESCAPE_REL_TOL)


@pytest.mark.parametrize('integrator', ['exact', 'euler'])
def test_projection_keeps_estimates_in_the_box_forever(integrator):
    cfg = BacksteppingConfig(projection=True, lambda1=0.1, lambda2=0.1, gamma_hat0=1.0,
                             integrator=integrator)
    t_star = gamma_escape_time_s(1.0, 0.1, 3.0, 2.0, 0.1)
    out, state, gammas = _run_constant_e2(cfg, int(10 * t_star / T_S), ESCAPE_E1_RAD)
    assert all(cfg.gamma_hat_min <= g <= cfg.gamma_hat_max for g in gammas)
    assert gammas[-1] == cfg.gamma_hat_max               # reached and held at the bound
    # η̂ grows at λ1 c e2² = 1.2 /s from 0.1: reaches eta_hat_max = 5 after ~4.1 s < 10 t*
    assert state.eta_hat == cfg.eta_hat_max
    # once at the bounds, further updates stay there
    for _ in range(100):
        state = backstepping_update(cfg, state, out, T_S)
        assert state == BacksteppingState(cfg.eta_hat_max, cfg.gamma_hat_max)


def test_eta_hat_monotone_and_exact_linear_growth():
    cfg = BacksteppingConfig(projection=False)
    state = backstepping_init(cfg)
    prev = state.eta_hat
    total = 0.0
    for k in range(500):
        x2 = 0.3 * math.sin(0.05 * k)               # e2 varies, including through zero
        out = backstepping_command(cfg, state, 0.01, 0.0, 0.0, 0.0, x2, 0.1, B0)
        state = backstepping_update(cfg, state, out, T_S)
        assert state.eta_hat >= prev
        total += 0.1 * 3.0 * out.e2_radps ** 2 * T_S
        prev = state.eta_hat
    assert state.eta_hat == pytest.approx(0.1 + total, rel=SUM_REL_TOL)


def test_eta_projection_inside_a_sample_is_exact():
    # η̂ reaches its bound mid-sample: the γ̂ integral uses the clipped η̂(τ).
    cfg = BacksteppingConfig(projection=True, eta_hat_max=0.1005, gamma_hat_max=1e6)
    state = BacksteppingState(eta_hat=0.1, gamma_hat=0.1)
    out = backstepping_command(cfg, state, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, B0)   # e2 = 1
    new = backstepping_update(cfg, state, out, T_S)
    rate = 0.1 * 3.0                                    # λ1 c e2²: hits the bound at τ = 1/600
    t_hit = 0.0005 / rate
    eta_int = 0.1 * t_hit + 0.5 * rate * t_hit ** 2 + 0.1005 * (T_S - t_hit)
    big_k = 0.1 * 3.0 * (out.vartheta_radps2 * T_S + eta_int)
    assert new.eta_hat == 0.1005
    assert new.gamma_hat == pytest.approx(0.1 / math.sqrt(1 - 2 * 0.01 * big_k),
                                          abs=ROUNDING_TOL)


def test_config_validation_and_yaml_mapping():
    cfg = from_mapping(BacksteppingConfig, {'c1': 5, 'law': 'proof', 'gamma_hat_max': 4})
    assert cfg.c1 == 5.0 and cfg.law == 'proof' and cfg.gamma_hat_max == 4.0
    with pytest.raises(ConfigError, match='law'):
        BacksteppingConfig(law='typo')
    with pytest.raises(ConfigError, match='c1'):
        BacksteppingConfig(c1=0.0)
    with pytest.raises(ConfigError, match='gamma_hat0'):
        BacksteppingConfig(gamma_hat0=20.0)               # outside the default box
    BacksteppingConfig(gamma_hat0=20.0, projection=False)  # fine without projection
    with pytest.raises(ConfigError, match='gamma_hat_min'):
        BacksteppingConfig(gamma_hat_min=2.0, gamma_hat_max=1.0)
    with pytest.raises(ConfigError, match='unknown key'):
        from_mapping(BacksteppingConfig, {'c3': 1.0})
    with pytest.raises(ConfigError, match='feedback'):
        BacksteppingConfig(feedback='both')


def test_escape_inside_one_sample_is_inf_then_clipped_by_projection():
    # 2 γ̂² K ≥ 1 within one sample: the exact solution escapes (γ̂ = inf); projection clips it.
    free = BacksteppingConfig(projection=False, gamma_hat0=5.0, lambda2=1e3)
    boxed = dataclasses.replace(free, projection=True, gamma_hat_max=10.0)
    state = BacksteppingState(eta_hat=0.1, gamma_hat=5.0)
    out = backstepping_command(free, state, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, B0)     # e2 = 2
    big_k = 1e3 * 3.0 * 4.0 * (out.vartheta_radps2 * T_S + 0.1 * T_S
                               + 0.5 * 0.1 * 3.0 * 4.0 * T_S ** 2)
    assert 1.0 - 2.0 * 25.0 * big_k <= 0.0                       # the denominator of (26)
    assert math.isinf(backstepping_update(free, state, out, T_S).gamma_hat)
    assert backstepping_update(boxed, state, out, T_S).gamma_hat == 10.0
    # Euler never escapes in one step: it overshoots to a finite value, clipped as well.
    euler = dataclasses.replace(free, integrator='euler')
    assert math.isfinite(backstepping_update(euler, state, out, T_S).gamma_hat)
    assert backstepping_update(dataclasses.replace(boxed, integrator='euler'), state, out,
                               T_S).gamma_hat == 10.0


def test_eta_at_its_bound_already_integrates_at_the_bound():
    cfg = BacksteppingConfig(projection=True, eta_hat_max=0.1, gamma_hat_max=1e6)
    state = BacksteppingState(eta_hat=0.1, gamma_hat=0.1)
    out = backstepping_command(cfg, state, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, B0)       # e2 = 1
    new = backstepping_update(cfg, state, out, T_S)
    big_k = 0.1 * 3.0 * (out.vartheta_radps2 * T_S + 0.1 * T_S)                    # t_hit = 0
    assert new.eta_hat == 0.1
    assert new.gamma_hat == pytest.approx(0.1 / math.sqrt(1 - 2 * 0.01 * big_k),
                                          abs=ROUNDING_TOL)


def test_no_error_means_no_adaptation():
    cfg = BacksteppingConfig()
    state = BacksteppingState(eta_hat=0.3, gamma_hat=0.5)
    out = backstepping_command(cfg, state, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, B0)        # e2 = 0
    assert out.e2_radps == 0.0 and out.fin_cmd_rad == 0.0
    assert backstepping_update(cfg, state, out, T_S) == state
    assert gamma_escape_time_s(0.5, 0.1, 3.0, 0.0, 0.4) == math.inf


def test_python_face_is_the_kernels_with_the_compiled_parameters():
    cfg = BacksteppingConfig(law='proof', projection=False, integrator='euler', c1=7.0)
    p = compile_backstepping(cfg, T_S)
    assert p == K.BacksteppingParams(7.0, 20.0, 3.0, 0.1, 0.1, K.LAW_PROOF, False, 0.01, 10.0,
                                     5.0, K.UPDATE_EULER, T_S)
    assert compile_backstepping(cfg, T_S) is p                   # cached per (config, T)
    state = BacksteppingState(eta_hat=0.3, gamma_hat=0.5)
    args = (0.05, 0.01, 0.003, 0.03, 0.05, 0.2, B0)
    out = backstepping_command(cfg, state, *args)
    assert out == K.backstepping_command(p, state, *args)
    assert backstepping_update(cfg, state, out, T_S) == K.backstepping_update(p, state, out)
    printed = compile_backstepping(BacksteppingConfig(), T_S)
    assert (printed.law, printed.integrator, printed.projection) == (K.LAW_PRINTED,
                                                                     K.UPDATE_EXACT, True)
