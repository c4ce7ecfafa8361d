"""Reference profiles (hsv_reference.profiles over hsv_reference.kernels) and the reference core.

Verifies: analytic derivatives against finite differences; continuity and the documented jumps;
the note's shape facts of the reentry profile (smooth and abrupt, with and without sine_ramp);
waypoint semantics and errors; the CSV spline against a known function and scipy's own
evaluation, its parsing errors; configuration (keys in use, errors); ReferenceCore samples the
profile at each stamp.
"""
import math

import numpy as np
import pytest

from hsv_msgs_py.config import ConfigError, from_mapping
from hsv_reference import kernels as K
from hsv_reference.core import ReferenceCore, ReferenceNodeConfig
from hsv_reference.profiles import (
    CSV_MIN_ROWS,
    ProfileError,
    ReferenceConfig,
    ReferenceSample,
    check_waypoints,
    cosine_blend,
    csv_profile,
    make_profile,
    reentry_profile,
    waypoint_profile,
)

PHI0_RAD = math.radians(3.301)  # trim alpha at the design point; γ = 0 so trim pitch = alpha
DEG = math.radians(1.0)

# Central differences with step H: truncation ≈ H²/6 · (next derivative). The largest third and
# fourth derivatives appear with T_r = 1 s: 5° π³/2 ≈ 1.4 rad/s³ and 5° π⁴/2 ≈ 4.3 rad/s⁴, so
# the truncation is < 1e-8 and rounding (eps·φ/H ≈ 1e-13) is negligible; 1e-7 leaves margin.
FD_STEP_S = 1e-4
FD_TOL = 1e-7
# Time kept away from a derivative jump when finite-differencing (several FD steps).
JUMP_GUARD_S = 5 * FD_STEP_S
# One-sided limits at a breakpoint are taken at ±EPS; a continuous quantity then changes by at
# most 2·EPS·(bound of its derivative, < 10 in these units) < 1e-8.
EPS_S = 1e-9
CONT_TOL = 1e-8
# Values in the held segments are sums of a few exact floats: rounding only.
HOLD_TOL = 1e-14
# The cosine blend at its midpoint: ½ − ½ cos(π/2) and ½ (π/T) sin(π/2), one rounding each.
BLEND_TOL = 1e-15
# sin(2π) is −2.4e-16, not 0, times the amplitude, on top of the held blends' sum.
SINE_END_TOL = 1e-12
# One-sided limits at ±EPS_S: the jump is read with cos(π EPS/T) ≈ 1 and EPS·slope offsets.
JUMP_REL_TOL = 1e-6
# Peak blend rate amp·π/(2T) at mid-blend: a few roundings.
PEAK_RATE_REL_TOL = 1e-12
# Peak blend acceleration amp·π²/(2T²) read EPS_S inside the blend ends: cos(π EPS/T) = 1 to
# 1e-17, the rest rounding.
PEAK_ACC_REL_TOL = 1e-9

REENTRY_BREAKS_S = (20.0, 60.0, 100.0)  # blend starts of the note's formula
SINE_START_S = 120.0
SINE_RATE_JUMP_RADPS = math.radians(1.5) * 2.0 * math.pi / 15.0  # 1.5° · 2π/15 ≈ 0.01097


def _jump_points(transition_s):
    return [b for t0 in REENTRY_BREAKS_S for b in (t0, t0 + transition_s)] + [SINE_START_S]


def _fd_check(profile, times, jumps):
    """Max |analytic − central difference| of φ̇ (from φ) and φ̈ (from φ̇) away from jumps."""
    worst_dot = worst_ddot = 0.0
    checked = 0
    for t in times:
        if any(abs(t - b) < JUMP_GUARD_S for b in jumps):
            continue
        lo, mid, hi = (profile.sample(t + d) for d in (-FD_STEP_S, 0.0, FD_STEP_S))
        worst_dot = max(worst_dot, abs((hi.phi_rad - lo.phi_rad) / (2 * FD_STEP_S)
                                       - mid.phi_dot_radps))
        worst_ddot = max(worst_ddot, abs((hi.phi_dot_radps - lo.phi_dot_radps) / (2 * FD_STEP_S)
                                         - mid.phi_ddot_radps2))
        checked += 1
    return worst_dot, worst_ddot, checked


def _times(t_end, transition_s):
    """A regular grid, points inside every blend, and seeded random times."""
    rng = np.random.default_rng(20240611)
    inside = [t0 + f * transition_s for t0 in REENTRY_BREAKS_S + (SINE_START_S,)
              for f in (0.01, 0.1, 0.25, 0.5, 0.77, 0.99)]
    return list(np.linspace(-5.0, t_end, 1201)) + inside + list(rng.uniform(0.0, t_end, 400))


def _limits(profile, t):
    return profile.sample(t - EPS_S), profile.sample(t + EPS_S)


# --- cosine blend ---------------------------------------------------------------------------

def test_cosine_blend_ends_and_midpoint():
    assert cosine_blend(-1.0, 10.0) == (0.0, 0.0, 0.0)
    assert cosine_blend(10.0, 10.0) == (1.0, 0.0, 0.0)
    s, ds, dds = cosine_blend(5.0, 10.0)
    assert s == pytest.approx(0.5, abs=BLEND_TOL)
    assert ds == pytest.approx(math.pi / 20.0, rel=BLEND_TOL)  # peak rate π/(2T)
    assert dds == pytest.approx(0.0, abs=BLEND_TOL)


# --- reentry profile ------------------------------------------------------------------------

@pytest.mark.parametrize('transition_s', [10.0, 1.0])
def test_reentry_shape_facts(transition_s):
    p = reentry_profile(PHI0_RAD, transition_s)
    assert p.sample(0.0).phi_rad == pytest.approx(PHI0_RAD, abs=HOLD_TOL)
    assert p.sample(40.0).phi_rad == pytest.approx(PHI0_RAD + 3 * DEG, abs=HOLD_TOL)
    assert p.sample(80.0).phi_rad == pytest.approx(PHI0_RAD - 2 * DEG, abs=HOLD_TOL)
    assert p.sample(115.0).phi_rad == pytest.approx(PHI0_RAD, abs=HOLD_TOL)
    # Sine: a quarter period after 120 s it is at +1.5°, at 150 s back at φ0.
    assert p.sample(123.75).phi_rad == pytest.approx(PHI0_RAD + 1.5 * DEG, abs=HOLD_TOL)
    assert p.sample(150.0).phi_rad == pytest.approx(PHI0_RAD, abs=SINE_END_TOL)
    for t in (0.0, 40.0, 80.0, 115.0):
        assert p.sample(t)[1:] == (0.0, 0.0)
    assert p.duration_hint_s == 150.0
    assert isinstance(p.sample(30.0), ReferenceSample)


@pytest.mark.parametrize('transition_s', [10.0, 1.0])
def test_reentry_derivatives_match_finite_differences(transition_s):
    p = reentry_profile(PHI0_RAD, transition_s)
    worst_dot, worst_ddot, checked = _fd_check(p, _times(150.0, transition_s),
                                               _jump_points(transition_s))
    assert checked > 1500
    assert worst_dot < FD_TOL
    assert worst_ddot < FD_TOL


@pytest.mark.parametrize('transition_s', [10.0, 1.0])
def test_reentry_continuity_and_documented_jumps(transition_s):
    p = reentry_profile(PHI0_RAD, transition_s)
    for b in _jump_points(transition_s):
        left, right = _limits(p, b)
        assert abs(right.phi_rad - left.phi_rad) < CONT_TOL, f'phi jumps at {b} s'
        if b != SINE_START_S:
            assert abs(right.phi_dot_radps - left.phi_dot_radps) < CONT_TOL, f'rate jumps at {b}'
    # φ̇ jumps at 120 s by the sine's initial slope.
    left, right = _limits(p, SINE_START_S)
    assert right.phi_dot_radps - left.phi_dot_radps == pytest.approx(SINE_RATE_JUMP_RADPS,
                                                                      rel=JUMP_REL_TOL)
    # φ̈ is continuous at 120 s (sin'' = 0 there, no blend active for T_r <= 20 s).
    assert abs(right.phi_ddot_radps2 - left.phi_ddot_radps2) < CONT_TOL
    # φ̈ jumps by ±amp π²/(2 T²) at each blend start/end (relative 1e-6: cos(π·EPS/T) ≈ 1).
    for t0, amp_deg in ((20.0, 3.0), (60.0, -5.0), (100.0, 2.0)):
        jump = math.radians(amp_deg) * math.pi ** 2 / (2 * transition_s ** 2)
        left, right = _limits(p, t0)
        assert right.phi_ddot_radps2 - left.phi_ddot_radps2 == pytest.approx(jump, rel=JUMP_REL_TOL)
        left, right = _limits(p, t0 + transition_s)
        assert right.phi_ddot_radps2 - left.phi_ddot_radps2 == pytest.approx(jump, rel=JUMP_REL_TOL)


def test_abrupt_variant_is_ten_times_faster_and_hundred_times_harder():
    smooth, abrupt = reentry_profile(PHI0_RAD, 10.0), reentry_profile(PHI0_RAD, 1.0)
    # Peak rate of a blend is amp·π/(2T), peak acceleration amp·π²/(2T²), both at known times.
    assert abrupt.sample(60.5).phi_dot_radps == pytest.approx(-5 * DEG * math.pi / 2,
                                                                rel=PEAK_RATE_REL_TOL)
    assert smooth.sample(65.0).phi_dot_radps == pytest.approx(-5 * DEG * math.pi / 20,
                                                                rel=PEAK_RATE_REL_TOL)
    # Peak |φ̈| = amp π²/(2T²), just inside the blend ends (cos(π·EPS/T) = 1 to 1e-17).
    peak = 5 * DEG * math.pi ** 2 / 2
    assert abrupt.sample(60.0 + EPS_S).phi_ddot_radps2 == pytest.approx(-peak, rel=PEAK_ACC_REL_TOL)
    assert abrupt.sample(61.0 - EPS_S).phi_ddot_radps2 == pytest.approx(peak, rel=PEAK_ACC_REL_TOL)
    assert smooth.sample(60.0 + EPS_S).phi_ddot_radps2 == pytest.approx(-peak / 100,
                                                                       rel=PEAK_ACC_REL_TOL)
    assert abrupt.sample(21.0).phi_rad == pytest.approx(PHI0_RAD + 3 * DEG, abs=HOLD_TOL)


def test_sine_ramp_option_is_smooth_at_120s():
    p = reentry_profile(PHI0_RAD, 10.0, sine_ramp=True)
    left, right = _limits(p, SINE_START_S)
    assert abs(right.phi_dot_radps - left.phi_dot_radps) < CONT_TOL
    assert abs(right.phi_ddot_radps2 - left.phi_ddot_radps2) < CONT_TOL
    worst_dot, worst_ddot, _ = _fd_check(p, np.linspace(118.0, 150.0, 801), [130.0])
    assert worst_dot < FD_TOL and worst_ddot < FD_TOL
    # After the ramp the sine is the note's one.
    plain = reentry_profile(PHI0_RAD, 10.0)
    assert p.sample(140.0) == pytest.approx(plain.sample(140.0), abs=HOLD_TOL)


# --- waypoints ------------------------------------------------------------------------------

WAYPOINTS = [(0.0, PHI0_RAD), (20.0, PHI0_RAD + 3 * DEG), (60.0, PHI0_RAD - 2 * DEG),
             (100.0, PHI0_RAD)]


@pytest.mark.parametrize('transition_s', [10.0, 1.0])
def test_waypoints_reproduce_reentry_steps(transition_s):
    w = waypoint_profile(WAYPOINTS, transition_s)
    r = reentry_profile(PHI0_RAD, transition_s)
    for t in np.linspace(-10.0, 119.0, 2000):
        assert w.sample(t) == pytest.approx(r.sample(t), abs=HOLD_TOL)
    assert w.duration_hint_s == 100.0 + transition_s


def test_waypoints_c1_and_derivatives():
    points = [(5.0, 0.01), (12.0, -0.02), (19.5, 0.04), (27.0, 0.04), (40.0, 0.0)]
    transition_s = 7.5  # 19.5 → 27 is exactly one transition: moves touch, still C1
    w = waypoint_profile(points, transition_s)
    breaks = [t for t, _ in points] + [t + transition_s for t, _ in points]
    for b in breaks:
        left, right = _limits(w, b)
        assert abs(right.phi_rad - left.phi_rad) < CONT_TOL, f'phi jumps at {b}'
        assert abs(right.phi_dot_radps - left.phi_dot_radps) < CONT_TOL, f'rate jumps at {b}'
    worst_dot, worst_ddot, checked = _fd_check(w, np.linspace(0.0, 50.0, 2001), breaks)
    assert checked > 1900 and worst_dot < FD_TOL and worst_ddot < FD_TOL
    # Semantics: the first pitch holds before t_1, each waypoint is reached transition_s later.
    assert w.sample(-100.0).phi_rad == w.sample(11.9).phi_rad == 0.01
    for (t, pitch) in points[1:]:
        assert w.sample(t).phi_rad == pytest.approx(w.sample(t - EPS_S).phi_rad, abs=CONT_TOL)
        assert w.sample(t + transition_s).phi_rad == pytest.approx(pitch, abs=HOLD_TOL)


@pytest.mark.parametrize('points, transition_s, message', [
    ([], 10.0, 'no waypoints'),
    ([(0.0, 0.0), (0.0, 0.1)], 10.0, 'waypoint 1 (t = 0 s) is not after waypoint 0'),
    ([(0.0, 0.0), (20.0, 0.1), (25.0, 0.0)], 10.0, 'waypoint 2 (t = 25 s)'),
    ([(0.0, 0.0), (20.0, 0.1), (30.0, 0.0), (35.0, 0.1)], 10.0, 'waypoint 3 (t = 35 s)'),
    ([(0.0, 0.0), (float('nan'), 0.1)], 10.0, 'waypoint 1'),
    ([(0.0, 0.0), (1.0,)], 10.0, 'waypoint 1'),
    ([(0.0, 0.0)], 0.0, 'transition_s'),
])
def test_bad_waypoints_name_the_offender(points, transition_s, message):
    with pytest.raises(ProfileError) as info:
        check_waypoints(points, transition_s)
    assert message in str(info.value)
    assert '\n' not in str(info.value)


def test_first_move_may_start_right_after_the_first_waypoint():
    # Only moves overlap; waypoint 0 has no move, so t_1 − t_0 < transition_s is fine.
    w = waypoint_profile([(0.0, 0.0), (1.0, 0.1), (11.0, 0.0)], 10.0)
    assert w.sample(11.0).phi_rad == pytest.approx(0.1, abs=HOLD_TOL)


# --- CSV ------------------------------------------------------------------------------------

# Known smooth function sampled every 0.25 s over 60 s, written in degrees.
CSV_DT_S = 0.25


def _pitch_deg(t):
    return 3.0 + 2.0 * np.sin(0.3 * t) + 0.5 * np.cos(0.11 * t)


def _pitch_dot_degps(t):
    return 0.6 * np.cos(0.3 * t) - 0.055 * np.sin(0.11 * t)


def _pitch_ddot_degps2(t):
    return -0.18 * np.sin(0.3 * t) - 0.00605 * np.cos(0.11 * t)


# Cubic-spline interpolation error with knot spacing h: ≲ 5/384 h⁴ |f⁗| (value), h³/24 |f⁗|
# (rate), h²/12 |f⁗| (acceleration); |f⁗| ≤ 2°·0.3⁴ ≈ 2.8e-4 rad/s⁴ and h = 0.25 s give
# 1.4e-8, 1.8e-7, 1.5e-6. Measured: 2.5e-8, 3.4e-7, 7.6e-6, the worst near the not-a-knot ends
# (interior 2.9e-9, 3.6e-8, 1.5e-6). Tolerances are the measured worst ×4 or more.
CSV_PHI_TOL = 1e-7
CSV_RATE_TOL = 2e-6
CSV_ACC_TOL = 5e-5
# The hand-evaluated segments must equal scipy's evaluation up to rounding.
SPLINE_EVAL_TOL = 1e-12
# A not-a-knot spline through a cubic is that cubic: its value and second derivative up to the
# rounding of the spline solve (values ~0.1 rad, accelerations amplified by 1/h²).
CUBIC_TOL = 1e-12
CUBIC_ACC_TOL = 1e-10
# At a knot the spline returns the data point up to one rounding.
KNOT_TOL = 1e-15


def _write_csv(path, times, pitches_deg, header='time_s,pitch_deg'):
    lines = [header] + [f'{float(t)!r},{float(p)!r}' for t, p in zip(times, pitches_deg)]
    path.write_text('\n'.join(lines) + '\n')
    return path


def test_csv_round_trip(tmp_path):
    times = np.arange(0.0, 60.0 + CSV_DT_S / 2, CSV_DT_S)
    pitch_deg = _pitch_deg(times)
    path = _write_csv(tmp_path / 'ref.csv', times, pitch_deg)
    p = csv_profile(path)
    probe = np.linspace(0.0, 60.0, 1777)[1:-1]  # the ends are held (zero derivatives)
    got = np.array([p.sample(t) for t in probe])
    assert np.max(np.abs(got[:, 0] - np.radians(_pitch_deg(probe)))) < CSV_PHI_TOL
    assert np.max(np.abs(got[:, 1] - np.radians(_pitch_dot_degps(probe)))) < CSV_RATE_TOL
    assert np.max(np.abs(got[:, 2] - np.radians(_pitch_ddot_degps2(probe)))) < CSV_ACC_TOL
    # Same numbers as scipy's own evaluation.
    from scipy.interpolate import CubicSpline
    ref = CubicSpline(times, np.radians(_pitch_deg(times)), bc_type='not-a-knot')
    for nu in range(3):
        assert np.max(np.abs(got[:, nu] - ref(probe, nu))) < SPLINE_EVAL_TOL
    # Held outside the table, zero derivatives: the file's first and last pitch, exactly (the
    # numbers written, not np.sin evaluated again: numpy may round an array and a scalar apart).
    assert p.sample(-3.0) == (math.radians(pitch_deg[0]), 0.0, 0.0)
    assert p.sample(61.0) == (math.radians(pitch_deg[-1]), 0.0, 0.0)
    assert p.duration_hint_s == 60.0


def test_csv_reproduces_a_cubic_exactly(tmp_path):
    # Not-a-knot interpolates a cubic exactly, even on unequal spacing.
    times = np.array([0.0, 0.7, 1.5, 3.0, 3.2, 5.0])
    cubic_deg = 0.1 * times ** 3 - 0.5 * times ** 2 + times + 2.0
    p = csv_profile(_write_csv(tmp_path / 'cubic.csv', times, cubic_deg))
    for t in np.linspace(0.0, 5.0, 101)[1:-1]:
        s = p.sample(t)
        assert s.phi_rad == pytest.approx(math.radians(0.1 * t ** 3 - 0.5 * t ** 2 + t + 2.0),
                                          abs=CUBIC_TOL)
        assert s.phi_ddot_radps2 == pytest.approx(math.radians(0.6 * t - 1.0), abs=CUBIC_ACC_TOL)


def test_csv_extra_columns_any_order_and_blank_lines(tmp_path):
    path = tmp_path / 'cols.csv'
    path.write_text(' pitch_deg , note, time_s\n1.0,a,0\n\n2.0,b,1\n3.0,c,2\n4.0,d,3\n')
    p = csv_profile(path)
    assert p.sample(1.0).phi_rad == pytest.approx(math.radians(2.0), abs=KNOT_TOL)


@pytest.mark.parametrize('text, message', [
    ('time_s,pitch\n0,1\n1,2\n2,3\n3,4\n', "missing column 'pitch_deg'"),
    ('time_s,pitch_deg\n0,1\n1,2\n2,x\n3,4\n', "line 4 column 'pitch_deg': 'x' is not a finite"),
    ('time_s,pitch_deg\n0,1\n,2\n2,3\n3,4\n', "line 3 column 'time_s': '' is not a finite"),
    ('time_s,pitch_deg\n0,1\n1,nan\n2,3\n3,4\n', "line 3 column 'pitch_deg'"),
    ('time_s,pitch_deg\n0,1\n1,2\n3,4\n', f'3 data rows, at least {CSV_MIN_ROWS}'),
    ('time_s,pitch_deg\n0,1\n1,2\n1,3\n3,4\n', 'line 4: time_s = 1 is not after'),
    ('', 'empty file'),
])
def test_bad_csv_gives_one_line_error(tmp_path, text, message):
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(ProfileError) as info:
        csv_profile(path)
    assert message in str(info.value)
    assert '\n' not in str(info.value)


def test_missing_csv_file(tmp_path):
    with pytest.raises(ProfileError, match='cannot open'):
        csv_profile(tmp_path / 'nope.csv')


# --- configuration --------------------------------------------------------------------------

def test_config_defaults_build_the_note_profile():
    cfg = ReferenceConfig()
    assert (cfg.profile, cfg.transition_s, cfg.waypoints_relative) == ('reentry', 10.0, True)
    p = make_profile(cfg, PHI0_RAD)
    assert p.sample(80.0).phi_rad == pytest.approx(PHI0_RAD - 2 * DEG, abs=HOLD_TOL)


def test_config_waypoints_relative_and_absolute():
    flat = {'profile': 'waypoints', 'waypoints_deg': [0, 0, 10, 2, 30, -1], 'transition_s': 5}
    rel = make_profile(from_mapping(ReferenceConfig, flat), PHI0_RAD)
    assert rel.sample(20.0).phi_rad == pytest.approx(PHI0_RAD + 2 * DEG, abs=HOLD_TOL)
    absolute = make_profile(from_mapping(ReferenceConfig, {**flat, 'waypoints_relative': False}),
                            PHI0_RAD)
    assert absolute.sample(40.0).phi_rad == pytest.approx(-1 * DEG, abs=HOLD_TOL)


def test_config_csv(tmp_path, monkeypatch):
    times = np.arange(0.0, 10.0, 1.0)
    _write_csv(tmp_path / 'r.csv', times, _pitch_deg(times))
    monkeypatch.chdir(tmp_path)  # relative paths are relative to the current directory
    p = make_profile(ReferenceConfig(profile='csv', csv_file='r.csv'), PHI0_RAD)
    assert p.sample(3.0).phi_rad == pytest.approx(math.radians(_pitch_deg(3.0)), abs=KNOT_TOL)


@pytest.mark.parametrize('mapping, message', [
    ({'profile': 'spline'}, "profile = 'spline' is not allowed"),
    ({'transition_s': 0.0}, 'transition_s = 0.0 is out of range'),
    ({'transition_s': 101.0}, 'transition_s = 101.0 is out of range'),
    ({'waypoints_deg': [0, 1, 2]}, 'waypoints_deg has 3 numbers'),
    ({'profile': 'waypoints', 'waypoints_deg': [0, 0, 10, 1, 15, 2]},
     'waypoints_deg: waypoint 2 (t = 15 s)'),
    ({'profile': 'csv'}, "csv_file = '' but profile = 'csv'"),
    ({'profle': 'csv'}, 'unknown key profle'),
])
def test_config_errors(mapping, message):
    with pytest.raises(ConfigError) as info:
        from_mapping(ReferenceConfig, mapping)
    assert message in str(info.value)


def test_overlapping_default_waypoints_do_not_block_other_profiles():
    # transition_s = 50 makes the default waypoints overlap; only profile='waypoints' cares.
    assert ReferenceConfig(transition_s=50.0).profile == 'reentry'
    with pytest.raises(ConfigError, match='moves overlap'):
        ReferenceConfig(profile='waypoints', transition_s=50.0)


def test_keys_in_use_follow_the_profile():
    assert ReferenceConfig().keys_in_use() == ('profile', 'transition_s', 'sine_ramp')
    assert ReferenceConfig(profile='waypoints').keys_in_use() == (
        'profile', 'transition_s', 'waypoints_deg', 'waypoints_relative')
    assert ReferenceConfig(profile='csv', csv_file='x.csv').keys_in_use() == ('profile',
                                                                              'csv_file')


def test_profile_data_are_the_kernel_parameters():
    p = reentry_profile(PHI0_RAD, 1.0, sine_ramp=True)
    rp = p.params
    assert (rp.kind, rp.phi0_rad, rp.transition_s, rp.sine_ramp) == (K.REF_REENTRY, PHI0_RAD,
                                                                     1.0, True)
    assert tuple(rp.step_t0_s) == (20.0, 60.0, 100.0)
    assert tuple(rp.step_amp_rad) == tuple(math.radians(a) for a in (3.0, -5.0, 2.0))
    assert (rp.sine_start_s, rp.sine_rate_radps) == (120.0, 2.0 * math.pi / 15.0)
    assert rp.wp_times_s.size == rp.knots_s.size == 0
    w = waypoint_profile(WAYPOINTS, 10.0).params
    assert w.kind == K.REF_WAYPOINTS and tuple(w.wp_times_s) == (0.0, 20.0, 60.0, 100.0)
    assert w.sine_start_s == math.inf and w.step_t0_s.size == 0
    for t in (0.0, 25.0, 125.0):
        assert p.sample(t) == ReferenceSample(*K.reference_sample(rp, t))
    assert 'reentry(' in repr(p) and 'sine_ramp=True' in repr(p)


def test_single_waypoint_holds_forever():
    w = waypoint_profile([(5.0, 0.03)], 10.0)
    assert w.duration_hint_s == 5.0
    for t in (-10.0, 5.0, 50.0):
        assert w.sample(t) == (0.03, 0.0, 0.0)


def test_reference_core_samples_the_profile_at_each_stamp():
    cfg = ReferenceNodeConfig(duration_s=2.0, reference=ReferenceConfig(transition_s=1.0),
                              initial_pitch_rad=PHI0_RAD)
    core = ReferenceCore(cfg)
    profile = reentry_profile(PHI0_RAD, 1.0)
    assert core.period_ns == 10_000_000 and core.final_ns == 2_000_000_000
    for k in (0, 1, 150, 200):
        t_ns = k * core.period_ns
        assert core.on_sample(t_ns) == profile.sample(t_ns / 1e9)
    with pytest.raises(ConfigError, match='initial_pitch_rad'):
        ReferenceNodeConfig(initial_pitch_rad=2.0)


def test_keys_the_profile_does_not_use_are_rejected_and_not_shown():
    """Issue: reference.waypoints_deg appeared in every scenario.yaml and the reentry profile
    silently ignored it. A value for a key the chosen profile does not read is an error; the
    resolved YAML shows only the keys the profile uses."""
    from hsv_msgs_py.config import to_mapping
    with pytest.raises(ConfigError) as err:
        from_mapping(ReferenceConfig, {'profile': 'reentry', 'waypoints_deg': [0, 0, 10, 2]})
    assert str(err.value) == ("waypoints_deg = (0.0, 0.0, 10.0, 2.0) is not used with profile = "
                              "'reentry': allowed keys for it are profile, transition_s, "
                              "sine_ramp")
    shown = to_mapping(from_mapping(ReferenceConfig, {'profile': 'reentry'}))
    assert 'waypoints_deg' not in shown and 'csv_file' not in shown
    assert set(to_mapping(from_mapping(ReferenceConfig, {
        'profile': 'waypoints', 'waypoints_deg': [0, 0, 10, 2]}))) >= {'waypoints_deg'}
