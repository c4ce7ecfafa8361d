"""Extended state observer, eq. (15) (hsv_eso.eso over hsv_eso.kernels) and the ESO node's core.

Verifies: pole placement of both discrete forms (characteristic polynomial and eigenvalues),
the zoh gains' closed form, stability against the sample time, exact convergence to a constant
disturbance, the analytic steady error for a sinusoidal one, the divergence of Euler beyond
ωo T = 2, the step against its matrix form, the role of the applied input, the init semantics,
one-line errors and configuration; EsoCore runs eso_init at k = 0 and then one update per sample
with the b0 of the interval that ended (scheduled or live).
"""
import math

import numpy as np
import pytest

from hsv_eso import kernels as EK
from hsv_eso.core import EsoCore, EsoNodeConfig, EsoOutput
from hsv_eso.eso import (
    EsoConfig,
    EsoState,
    design_pole,
    error_matrix,
    error_poles,
    eso_gains,
    eso_init,
    eso_step,
    eso_update,
    form_code,
    init_code,
    spectral_radius,
)
from hsv_msgs_py.b0 import B0Config, compile_b0
from hsv_msgs_py.config import ConfigError, from_mapping
from hsv_msgs_py.kernels import b0_radps2

FORMS = ('zoh_current', 'euler')
SAMPLE_TIME_S = 0.01          # the paper's 100 Hz
B0 = 2.8166                   # a4 at the design point [1/s²] (docs/model.md, "Check values")
D_SCALED = 0.16               # the scaled disturbance, ≈ 1.5e6 N m / J_z [rad/s²]
FIN_LIMIT_RAD = math.radians(30.0)

# Characteristic-polynomial coefficients from trace, minors and determinant of a 3×3 matrix
# whose products are O(1) (entries ~1/T² meet entries ~T²): rounding ~1e-15 per term.
CHARPOLY_TOL = 1e-12
# Eigenvalues of a triple eigenvalue move by ~(eps·‖M‖)^(1/3) ≈ (2e-16·1e4)^(1/3) ≈ 1.3e-4 for
# the largest ‖M‖ of the sweep (ωo = 300 rad/s at T = 0.01 s), hence a loose 1e-3.
EIG_TOL = 1e-3
# Steady estimation errors of an exactly modelled plant are zero; what remains is rounding of
# states of size ≤ ~50 (eps·50 ≈ 1e-14) amplified by the gains (≤ ~10): 1e-9 is far above it.
EXACT_TOL = 1e-9
# Simulated vs analytic discrete error for a sinusoid: the same linear recursion evaluated two
# ways; the transient (k² β^k after ≥ 1000 steps, < 1e-15) and rounding are all that differ.
SINE_TOL = 1e-11
# exp(−ωo T) of design_pole vs the same exp here: rounding only.
POLE_REL_TOL = 1e-14
# The gains use expm1 (accurate 1 − β), the closed form here 1 − exp: cancellation at
# 1 − β ≈ 0.05 costs ~2e-15 relative, cubed ~1e-14.
GAIN_REL_TOL = 1e-12
# ωo T from numpy.linspace lands on 2 only up to rounding.
WT_ROUNDING = 1e-12
# Amplitude of a least-squares sine fit to the simulated error vs amp·|E3|: the fit's rounding
# and the residual transient, both far below 1e-9.
SINE_FIT_REL_TOL = 1e-9
# Discrete observers tend to the continuous ESO at rate O(ωo T): measured |E3|/|E_c| − 1 ≈
# −0.16 ωo T (zoh) and −0.32 ωo T (euler) at w/ωo = 0.1; the bound is 0.5 ωo T.
CONTINUOUS_LIMIT_PER_WT = 0.5
# One step of (15) against its matrix form: a dozen operations on O(1)·O(100) values.
MATRIX_FORM_TOL = 1e-13


def _charpoly(m):
    """[1, c2, c1, c0] of det(zI − M) for a 3×3 matrix, without eigenvalues."""
    minors = (m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0] + m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]
              + m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
    return np.array([1.0, -np.trace(m), minors, -np.linalg.det(m)])


def _triple(p):
    return np.array([1.0, -3.0 * p, 3.0 * p * p, -p ** 3])


def _plant_step(y, v, t, dt, u, b0, d_const=0.0, amp=0.0, w=1.0):
    """Exact step of ÿ = d(t) + b0 u over [t, t+dt], u held, d = d_const + amp·sin(w t)."""
    c0, c1 = math.cos(w * t), math.cos(w * (t + dt))
    s0, s1 = math.sin(w * t), math.sin(w * (t + dt))
    acc = b0 * u + d_const
    y_next = y + v * dt + 0.5 * acc * dt * dt + (amp / w) * (dt * c0 - (s1 - s0) / w)
    v_next = v + acc * dt + (amp / w) * (c0 - c1)
    return y_next, v_next


def _config(form, bandwidth=5.0, **kw):
    return EsoConfig(bandwidth_radps=bandwidth, form=form, **kw)


# --- gains and poles ------------------------------------------------------------------------

WT_SWEEP = [0.05, 0.1, 0.3, 0.5, 1.0, 1.5, 1.9, 2.0, 2.2, 3.0]


@pytest.mark.parametrize('form', FORMS)
@pytest.mark.parametrize('wt', WT_SWEEP)
def test_error_poles_are_where_the_form_puts_them(form, wt):
    cfg = _config(form, wt / SAMPLE_TIME_S)
    pole = math.exp(-wt) if form == 'zoh_current' else 1.0 - wt
    assert design_pole(cfg, SAMPLE_TIME_S) == pytest.approx(pole, rel=POLE_REL_TOL)
    coeffs = _charpoly(error_matrix(cfg, SAMPLE_TIME_S))
    assert np.max(np.abs(coeffs - _triple(pole))) < CHARPOLY_TOL
    assert np.max(np.abs(error_poles(cfg, SAMPLE_TIME_S) - pole)) < EIG_TOL


def test_zoh_gains_closed_form():
    # Miklosovic, Radke & Gao (2006) with β = exp(−ωo T), written out independently.
    cfg = _config('zoh_current', 5.0)
    g = eso_gains(cfg, SAMPLE_TIME_S)
    b, t = math.exp(-0.05), SAMPLE_TIME_S
    assert (g.l1, g.l2, g.l3) == pytest.approx(
        (1 - b ** 3, 3 * (1 - b) ** 2 * (1 + b) / (2 * t), (1 - b) ** 3 / t ** 2), rel=GAIN_REL_TOL)
    assert eso_gains(cfg, SAMPLE_TIME_S) is g  # cached: the hot path never recomputes exp()


def test_stability_sweep_against_sample_time():
    for wt in np.linspace(0.05, 3.0, 60):
        zoh, eul = _config('zoh_current', wt / SAMPLE_TIME_S), _config('euler', wt / SAMPLE_TIME_S)
        assert spectral_radius(zoh, SAMPLE_TIME_S) < 1.0
        assert max(abs(error_poles(zoh, SAMPLE_TIME_S))) < 1.0 - EIG_TOL
        # Euler: |1 − ωo T| ≥ 1 exactly when ωo T ≥ 2 (the char. poly. test pins the pole).
        assert (spectral_radius(eul, SAMPLE_TIME_S) >= 1.0) == (wt >= 2.0 - WT_ROUNDING)
        if abs(wt - 2.0) > 0.02:
            assert (max(abs(error_poles(eul, SAMPLE_TIME_S))) > 1.0) == (wt > 2.0)


def _run(cfg, n_steps, dt=SAMPLE_TIME_S, y0=0.05, v0=0.0, u_plant=None, u_observer=None,
         b0=B0, d_const=0.0, amp=0.0, w=1.0, rate0=None):
    """Simulate plant + observer; u_* are callables of k (input over [t_{k−1}, t_k])."""
    u_plant = u_plant or (lambda k: 0.0)
    u_observer = u_observer or u_plant
    y, v = y0, v0
    state = eso_init(cfg, y, rate0)
    rows = []
    for k in range(1, n_steps + 1):
        t_prev = (k - 1) * dt
        y, v = _plant_step(y, v, t_prev, dt, u_plant(k), b0, d_const, amp, w)
        state = eso_update(cfg, dt, state, y, u_observer(k), b0)
        f_true = d_const + amp * math.sin(w * k * dt)
        rows.append((k * dt, y, v, f_true, state))
    return rows


# --- constant disturbance -------------------------------------------------------------------

def test_zoh_constant_disturbance_exact_with_varying_input():
    rng = np.random.default_rng(7)
    u_seq = rng.uniform(-0.5, 0.5, size=2001)
    u = lambda k: float(u_seq[k])  # noqa: E731 - a new applied fin every sample
    rows = _run(_config('zoh_current'), 2000, u_plant=u, d_const=D_SCALED)
    for _t, y, v, f, s in rows[1000:]:  # after 10 s: the k² β^k transient is < 1e-15
        assert abs(s.f_hat_radps2 - f) < EXACT_TOL
        assert abs(s.x1_hat_rad - y) < EXACT_TOL
        assert abs(s.x2_hat_radps - v) < EXACT_TOL


@pytest.mark.parametrize('form', FORMS)
def test_constant_disturbance_and_input_exact_both_forms(form):
    u0 = 0.1
    rows = _run(_config(form), 2000, u_plant=lambda k: u0, d_const=D_SCALED)
    t, y, v, f, s = rows[-1]
    assert abs(s.f_hat_radps2 - D_SCALED) < EXACT_TOL
    assert abs(s.x1_hat_rad - y) < EXACT_TOL
    # zoh: x̂2 exact. euler: x̂2 = (y_{k+1} − y_k)/T, the rate half a sample later: v + T ÿ/2.
    bias = 0.0 if form == 'zoh_current' else 0.5 * SAMPLE_TIME_S * (D_SCALED + B0 * u0)
    assert abs(s.x2_hat_radps - v - bias) < EXACT_TOL


def test_the_applied_input_matters():
    u_cmd = 0.8  # rad, beyond the 30° fin limit
    u_applied = min(u_cmd, FIN_LIMIT_RAD)
    cfg = _config('zoh_current')
    runs = {
        'applied': _run(cfg, 1500, u_plant=lambda k: u_applied, d_const=D_SCALED),
        'commanded': _run(cfg, 1500, u_plant=lambda k: u_applied,
                          u_observer=lambda k: u_cmd, d_const=D_SCALED),
        'none': _run(cfg, 1500, u_plant=lambda k: u_applied, u_observer=lambda k: 0.0,
                     d_const=D_SCALED),
    }
    f_hat = {name: rows[-1][4].f_hat_radps2 for name, rows in runs.items()}
    assert f_hat['applied'] == pytest.approx(D_SCALED, abs=EXACT_TOL)
    assert f_hat['commanded'] == pytest.approx(D_SCALED + B0 * (u_applied - u_cmd),
                                               abs=EXACT_TOL)
    assert f_hat['none'] == pytest.approx(D_SCALED + B0 * u_applied, abs=EXACT_TOL)
    assert runs['applied'][-1][4].u_applied_rad == u_applied  # the state records it


# --- sinusoidal disturbance -----------------------------------------------------------------

def _discrete_error_phasor(cfg, dt, w):
    """Steady (f − f̂)/f phasor at the samples for f = e^{jwt} on ÿ = f (u = 0).

    Over one interval the plant departs from the ZOH model by w_k = f_{k−1}·W with
    W = [∫(T−τ)e^{jwτ}dτ − T²/2, ∫e^{jwτ}dτ − T, e^{jwT} − 1]. zoh_current:
    e_k = M e_{k−1} + (I − LC) w_k; euler: e_k = M e_{k−1} + w_k + [T²/2 f_{k−1}, 0, 0].
    Hence E = (zI − M)⁻¹ V at z = e^{jwT}; returns the f component E3.
    """
    g = eso_gains(cfg, dt)
    s, z = 1j * w, np.exp(1j * w * dt)
    big_w = np.array([(z - 1 - s * dt) / s ** 2 - dt * dt / 2, (z - 1) / s - dt, z - 1])
    if cfg.form == 'zoh_current':
        v = (np.eye(3) - np.outer([g.l1, g.l2, g.l3], [1.0, 0.0, 0.0])) @ big_w
    else:
        v = big_w + np.array([dt * dt / 2, 0.0, 0.0])
    return np.linalg.solve(z * np.eye(3) - error_matrix(cfg, dt), v)[2]


def _continuous_error_gain(wo, w):
    """|f − f̂|/|f| of the continuous ESO (15): 1 − ωo³/(s + ωo)³ at s = jw.

    (= s(s² + 3ωo s + 3ωo²)/(s + ωo)³; ≈ 3w/ωo at low frequency, a lag of f̂ behind f.)
    """
    s = 1j * w
    return abs(1.0 - wo ** 3 / (s + wo) ** 3)


SINE_CASES = [  # (ωo [rad/s], T [s], w [rad/s])
    (5.0, 0.01, 0.5),    # the paper's ωo, rate and disturbance frequency
    (5.0, 0.01, 3.0),
    (20.0, 0.05, 2.0),   # ωo T = 1
    (5.0, 0.01, 20.0),   # above the bandwidth
]


@pytest.mark.parametrize('form', FORMS)
@pytest.mark.parametrize('wo, dt, w', SINE_CASES)
def test_sinusoidal_disturbance_steady_error_matches_analytic(form, wo, dt, w):
    cfg = _config(form, wo, initial_estimate='measurement')
    amp = D_SCALED
    n = max(int(round(30.0 / dt)), 2000)
    # v0 = −amp/w removes the ramp from y (ẏ = v0 + (amp/w)(1 − cos wt)): bounded states.
    rows = _run(cfg, n, dt=dt, v0=-amp / w, rate0=-amp / w, amp=amp, w=w)
    e3 = _discrete_error_phasor(cfg, dt, w)
    tail = rows[n // 2:]
    sim = np.array([f - s.f_hat_radps2 for t, y, v, f, s in tail])
    # f = Im(amp e^{jwt}), so the error is Im(amp E3 e^{jwt}).
    pred = amp * np.imag(e3 * np.exp(1j * w * np.array([r[0] for r in tail])))
    assert np.max(np.abs(sim - pred)) < SINE_TOL * max(1.0, amp)
    # Amplitude of a least-squares sine fit to the simulated error is amp·|E3|.
    times = np.array([r[0] for r in tail])
    basis = np.column_stack([np.sin(w * times), np.cos(w * times)])
    (a_sin, a_cos), *_ = np.linalg.lstsq(basis, sim, rcond=None)
    assert math.hypot(a_sin, a_cos) == pytest.approx(amp * abs(e3), rel=SINE_FIT_REL_TOL)
    # The discrete observers tend to the continuous ESO at rate O(ωo T).
    assert abs(abs(e3) / _continuous_error_gain(wo, w) - 1.0) < CONTINUOUS_LIMIT_PER_WT * wo * dt


# --- divergence demo ------------------------------------------------------------------------

def test_euler_diverges_at_wt_2_2_while_zoh_converges():
    wo = 2.2 / SAMPLE_TIME_S
    rows = {form: _run(_config(form, wo), 120, d_const=D_SCALED) for form in FORMS}
    err = {form: [abs(f - s.f_hat_radps2) for t, y, v, f, s in r] for form, r in rows.items()}
    assert err['zoh_current'][-1] < EXACT_TOL
    # |1 − 2.2|^k = 1.2^k: over the last 100 steps the error must grow by ≳ 1.2^100 ≈ 8e7.
    assert err['euler'][-1] > 1e7 * err['euler'][19]
    assert math.isfinite(err['euler'][-1])


# --- contract -------------------------------------------------------------------------------

@pytest.mark.parametrize('form', FORMS)
def test_step_equals_the_matrix_form(form):
    rng = np.random.default_rng(11)
    cfg = _config(form, 7.0)
    dt, b0, u, y = 0.02, 3.1, 0.2, 0.07
    x = rng.normal(size=3)
    y_prev = 0.04
    state = EsoState(*x, 0.0, y_prev, 5)
    out, status = eso_step(eso_gains(cfg, dt), state, y, u, b0)
    assert status == EK.STATUS_OK
    g = eso_gains(cfg, dt)
    phi = np.array([[1, dt, dt * dt / 2], [0, 1, dt], [0, 0, 1]])
    gam = b0 * np.array([dt * dt / 2, dt, 0.0])
    ell = np.array([g.l1, g.l2, g.l3])
    if form == 'zoh_current':
        prior = phi @ x + gam * u
        expect = prior + ell * (y - prior[0])
    else:  # x̂ + T·(15) evaluated at t_{k−1}, with y_{k−1} = y_prev
        a = np.array([[0, 1, 0], [0, 0, 1], [0, 0, 0]])
        lc = np.array([3 * 7.0, 3 * 7.0 ** 2, 7.0 ** 3])
        expect = x + dt * (a @ x - lc * (x[0] - y_prev) + np.array([0, b0 * u, 0]))
    assert np.allclose(out[:3], expect, rtol=MATRIX_FORM_TOL, atol=MATRIX_FORM_TOL)
    assert (out.u_applied_rad, out.y_rad, out.k) == (u, y, 6)
    assert eso_update(cfg, dt, state, y, u, b0) == out


def test_init_semantics():
    zero = eso_init(_config('zoh_current'), 0.06)
    assert zero == EsoState(0.0, 0.0, 0.0, 0.0, 0.06, 0)  # the paper's x̂(0) = 0
    prior = eso_init(_config('euler', x_hat0=(0.01, 0.02, 0.03)), 0.06, 0.5)
    assert prior[:3] == (0.01, 0.02, 0.03)
    meas = _config('zoh_current', initial_estimate='measurement')
    assert eso_init(meas, 0.06, 0.01) == EsoState(0.06, 0.01, 0.0, 0.0, 0.06, 0)
    assert eso_init(meas, 0.06) == EsoState(0.06, 0.0, 0.0, 0.0, 0.06, 0)


def test_bad_inputs_raise():
    cfg = _config('zoh_current')
    state = eso_init(cfg, 0.0)
    with pytest.raises(ValueError, match='non-finite'):
        eso_update(cfg, SAMPLE_TIME_S, state, float('nan'), 0.0, B0)
    with pytest.raises(ValueError, match='sample_time_s'):
        eso_update(cfg, 0.0, state, 0.0, 0.0, B0)
    with pytest.raises(ValueError, match='finite'):
        eso_init(cfg, float('inf'))


@pytest.mark.parametrize('mapping, message', [
    ({'bandwidth_radps': 0.0}, 'bandwidth_radps = 0.0 is out of range'),
    ({'bandwidth_radps': 2e4}, 'bandwidth_radps = 20000.0 is out of range'),
    ({'form': 'tustin'}, "form = 'tustin' is not allowed"),
    ({'initial_estimate': 'guess'}, "initial_estimate = 'guess' is not allowed"),
    ({'x_hat0': [0.0, 0.0]}, 'x_hat0 = [0.0, 0.0] has 2 numbers'),
    ({'omega': 5.0}, 'unknown key omega'),
])
def test_config_errors(mapping, message):
    with pytest.raises(ConfigError) as info:
        from_mapping(EsoConfig, mapping)
    assert message in str(info.value)


def test_config_from_yaml_mapping():
    cfg = from_mapping(EsoConfig, {'bandwidth_radps': 10, 'x_hat0': [0, 0, 1]})
    assert cfg.bandwidth_radps == 10.0 and cfg.x_hat0 == (0.0, 0.0, 1.0)
    assert EsoConfig().form == 'zoh_current' and EsoConfig().bandwidth_radps == 5.0


def test_form_and_init_codes():
    assert form_code(_config('zoh_current')) == EK.FORM_ZOH_CURRENT
    assert form_code(_config('euler')) == EK.FORM_EULER
    assert init_code(EsoConfig()) == EK.INIT_ZERO
    assert init_code(EsoConfig(initial_estimate='measurement')) == EK.INIT_MEASUREMENT
    g = eso_gains(_config('euler', 7.0), 0.02)
    assert (g.form, g.bandwidth_radps, g.sample_time_s, g.half_t2_s2) == (
        EK.FORM_EULER, 7.0, 0.02, 0.5 * 0.02 * 0.02)
    assert (g.l1, g.l2, g.l3) == (0.02 * 3.0 * 7.0, 0.02 * 3.0 * 49.0, 0.02 * 7.0 ** 3)


def test_a_rejected_update_leaves_the_kernel_state_unchanged():
    cfg = _config('zoh_current')
    state = EsoState(0.01, 0.02, 0.03, 0.04, 0.05, 3)
    for y, u, b0 in ((math.nan, 0.0, B0), (0.0, math.inf, B0), (0.0, 0.0, -math.inf)):
        new, status = eso_step(eso_gains(cfg, SAMPLE_TIME_S), state, y, u, b0)
        assert status == EK.STATUS_INPUT_NOT_FINITE and new == state
        with pytest.raises(ValueError, match='non-finite') as info:
            eso_update(cfg, SAMPLE_TIME_S, state, y, u, b0)
        assert '\n' not in str(info.value)


# --- the node's core ------------------------------------------------------------------------

def _core_inputs(n=300):
    rng = np.random.default_rng(5)
    return [(k * 10_000_000, 0.05 + 0.01 * math.sin(0.3 * k), 0.003 * math.cos(0.3 * k),
             float(rng.uniform(-0.1, 0.1)), 1.0e5 + 50.0 * k) for k in range(n)]


# The observer's b0 is the run's data (a4 and the gain per pascal of q̄ have no defaults).
GAIN_PER_PA = 2.5e-05
SCHEDULED = B0Config(feature_times_s=(0.0, 1.0, 2.0), a4_radps2=(2.8, 2.4, 3.1),
                     live_gain_per_pa=GAIN_PER_PA)


@pytest.mark.parametrize('b0', [SCHEDULED, B0Config(source='live', a4_radps2=(B0,),
                                                    live_gain_per_pa=GAIN_PER_PA)])
@pytest.mark.parametrize('eso', [EsoConfig(), EsoConfig(form='euler',
                                                        initial_estimate='measurement')])
def test_core_runs_init_then_one_update_per_sample(eso, b0):
    cfg = EsoNodeConfig(eso=eso, b0=b0)
    core = EsoCore(cfg)
    table = compile_b0(b0)
    assert core.needs_flight_condition == cfg.reads_true_state == (b0.source == 'live')
    state, b0_prev = None, 0.0
    for t_ns, pitch, rate, fin, qbar in _core_inputs():
        out = core.on_sample(t_ns, pitch, rate, fin, qbar)
        b0_now = b0_radps2(table, t_ns / 1e9, qbar)
        if state is None:
            state = eso_init(eso, pitch, rate)
        else:                                   # the b0 that went with the interval that ended
            state = eso_update(eso, SAMPLE_TIME_S, state, pitch, fin, b0_prev)
        b0_prev = b0_now
        assert isinstance(out, EsoOutput)
        assert out == (state.x1_hat_rad, state.x2_hat_radps, state.f_hat_radps2, b0_now)


def test_core_rejects_a_non_finite_sample():
    core = EsoCore(EsoNodeConfig(b0=SCHEDULED))
    core.on_sample(0, 0.05, 0.0, 0.0)
    with pytest.raises(ValueError, match='non-finite'):
        core.on_sample(10_000_000, math.nan, 0.0, 0.0)


def test_the_node_config_needs_the_runs_b0():
    with pytest.raises(TypeError, match='b0'):
        EsoNodeConfig()
    with pytest.raises(ConfigError, match=r'^b0\.a4_radps2 is required: it has no default'):
        from_mapping(EsoNodeConfig, {'b0': {'source': 'live'}})
