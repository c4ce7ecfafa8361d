"""The offline closed loop (plant + reference + ESO + controller), checked as physics.

Full 150 s runs of the paper's two comparison sets for both controllers, through the same
runner, bag and metrics code a user runs (``hsv-simulate``).
"""
import math
import subprocess
import sys

import numpy as np
import pytest

from hsv_bag.rosbag2 import open_bag
from hsv_bag.runbag import load_run
from hsv_bringup.metrics import recorded_lumped_disturbance
from hsv_bringup.offline import LoopFailure, simulate
from hsv_bringup.results import metrics_of
from hsv_bringup.scenario import load_scenario

# Tracking bounds. Nominal: the ESO cancels the slowly varying lumped disturbance and the
# smooth reference (T_r = 10 s, peak φ̈_r = 5° π²/(2·10²) ≈ 0.004 rad/s²) leaves an error of
# order φ̈_r / kp ≈ 0.004/60 rad ≈ 0.004°; 0.1° is a 25x margin. Disturbed: the abrupt steps
# (T_r = 1 s) have peak φ̈_r ≈ 5° π²/2 ≈ 0.43 rad/s², which neither law feeds forward fully,
# giving errors of order 0.43/kp(≈60) rad ≈ 0.4°, plus the ESO's lag on the 0.5 rad/s
# disturbance (residual ≈ 3w/ωo · A ≈ 0.06 rad/s², i.e. ≈ 0.06°); bound 1.0°.
MAX_ERR_NOMINAL_DEG = 0.1
MAX_ERR_DISTURBED_DEG = 1.0
# ESO accuracy: for a sinusoidal f the steady error amplitude is ≈ (3w/ωo)·A (hsv_eso tests);
# with the disturbed moment A = 1.5e6 N m / (0.8 J_z) = 0.198 rad/s², w = 0.5, ωo = 5 that is
# 0.059 rad/s² amplitude, 0.042 RMS. Bound: 1.5x that RMS, after the 2 s start transient of the
# paper's x̂(0) = 0 initialisation (observer settling time ≈ 10/ωo = 2 s).
FHAT_RMS_BOUND = 1.5 * 3 * 0.5 / 5.0 * 1.5e6 / (0.8 * 9.490726e6) / math.sqrt(2)
SETTLE_S = 2.0
FIN_TOL_RAD = 1e-12   # the applied fin is clipped exactly


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    out = {}
    for scenario in ('nominal', 'disturbed'):
        for controller in ('backstepping', 'adrc'):
            bag = tmp_path_factory.mktemp(f'{scenario}-{controller}') / 'bag'
            simulate(load_scenario(scenario), controller, bag)
            out[scenario, controller] = load_run(bag)
    return out


@pytest.mark.parametrize('controller', ['backstepping', 'adrc'])
@pytest.mark.parametrize('scenario,bound_deg', [('nominal', MAX_ERR_NOMINAL_DEG),
                                                ('disturbed', MAX_ERR_DISTURBED_DEG)])
def test_tracking_error_bounded(runs, scenario, controller, bound_deg):
    run = runs[scenario, controller]
    assert len(run.t_s) == 15001 and run.t_s[-1] == pytest.approx(150.0)
    m = metrics_of(run)
    assert m.max_err_deg < bound_deg, f'{scenario}/{controller}: max |e| {m.max_err_deg:.3f} deg'
    assert np.all(np.isfinite(run.true_state['pitch_rad']))


@pytest.mark.parametrize('controller', ['backstepping', 'adrc'])
def test_eso_tracks_true_lumped_disturbance(runs, controller):
    run = runs['disturbed', controller]
    keep = run.t_s > SETTLE_S
    f = recorded_lumped_disturbance(run.true_state, run.estimate)
    err = run.estimate['f_hat_radps2'][keep] - f[keep]
    rms = float(np.sqrt(np.mean(err ** 2)))
    assert rms < FHAT_RMS_BOUND, f'RMS(f̂ − f) = {rms:.4f} rad/s² (bound {FHAT_RMS_BOUND:.4f})'
    # and the estimate is not trivially zero: it carries the disturbance
    assert np.std(run.estimate['f_hat_radps2'][keep]) > 0.05


@pytest.mark.parametrize('controller', ['backstepping', 'adrc'])
def test_fin_never_exceeds_limit_even_when_saturating(tmp_path, controller):
    limit_deg = 1.0   # tighter than the ~±1.5° the disturbed run demands: saturation happens
    s = load_scenario('disturbed', [f'plant.fin_limit_deg={limit_deg}', 'duration_s=30'])
    simulate(s, controller, tmp_path / 'bag')
    run = load_run(tmp_path / 'bag')
    fin = run.true_state['fin_applied_rad']
    assert np.max(np.abs(fin)) <= math.radians(limit_deg) + FIN_TOL_RAD
    assert np.max(np.abs(run.fin_cmd_rad)) > math.radians(limit_deg), 'never saturated'
    assert metrics_of(run).sat_duty > 0.0


def test_paper_fin_limit_holds_in_disturbed_runs(runs):
    for run in runs.values():
        assert np.max(np.abs(run.true_state['fin_applied_rad'])) <= math.radians(30) + FIN_TOL_RAD


def test_bit_identical_across_runs(tmp_path):
    s = load_scenario('disturbed', ['duration_s=10', 'plant.pitch_noise_std_deg=0.01',
                                    'plant.noise_seed=7'])
    for name in ('a', 'b'):
        simulate(s, 'backstepping', tmp_path / name)
    a = list(open_bag(tmp_path / 'a').iter_raw())
    b = list(open_bag(tmp_path / 'b').iter_raw())
    assert len(a) == len(b) == 7 * 1001
    assert a == b   # same topics, same stamps, same bytes (our codecs zero the padding)


def test_cli_prints_metrics_and_law(tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'hsv_bringup.offline', '--controller', 'adrc',
                           '--scenario', 'nominal', '--duration', '2', '--out',
                           str(tmp_path / 'run'), '--quiet'], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'adrc (eq. 36 standard form, gains paper' in proc.stdout
    assert 'RMS e [deg]' in proc.stdout
    assert (tmp_path / 'run' / 'metrics.json').exists()
    assert (tmp_path / 'run' / 'bag' / 'metadata.yaml').exists()


@pytest.mark.parametrize('args,expected', [
    (['--set', 'plant.mass_scale=-1'], 'plant.mass_scale = -1.0 is out of range'),
    (['--set', 'plant.mas_scale=1'], 'unknown key plant.mas_scale'),
    (['--scenario', 'nope'], "unknown scenario 'nope'"),
    (['--duration', '0.001'], 'duration_s = 0.001 is shorter than one sample'),
    (['--set', 'sample_rate_hz=3'], 'sample_rate_hz = 3.0 does not give a whole number'),
    (['--controller', 'pid'], "law 'pid' is not registered: allowed backstepping"),
])
def test_cli_bad_input_one_line_error(tmp_path, args, expected):
    proc = subprocess.run([sys.executable, '-m', 'hsv_bringup.offline', '--out',
                           str(tmp_path / 'run'), *args], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], proc.stderr


def test_a_run_leaving_the_fit_box_says_so_everywhere(tmp_path):
    """--set plant.disturbance_amplitude_nm=3e7 drives alpha past 8 deg within 2 s: the run is
    marked outside the model's validity in its metrics, bag and console."""
    proc = subprocess.run([sys.executable, '-m', 'hsv_bringup.offline', '--scenario',
                           'nominal', '--duration', '5', '--set',
                           'plant.disturbance_amplitude_nm=3e7', '--out', str(tmp_path / 'r'),
                           '--quiet'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'warning: left the winged-cone fit box: alpha from t = ' in proc.stderr
    assert 'OUTSIDE the winged-cone fit box' in proc.stdout and ' † |' in proc.stdout
    metrics = __import__('json').loads((tmp_path / 'r' / 'metrics.json').read_text())
    assert metrics['metrics']['outside_fit_box'][0].startswith('alpha from t = ')
    run = load_run(tmp_path / 'r' / 'bag')
    info = __import__('yaml').safe_load(run.custom_data['hsv.run'])
    assert info['outside_fit_box'] == metrics['metrics']['outside_fit_box']
    assert not metrics_of(run).valid


def test_a_run_that_leaves_the_model_stops_with_its_bag_readable(tmp_path):
    """A 60° dive leaves the atmosphere table at t = 10.86 s: the run stops there with a
    one-line error, and its bag holds every complete sample (the design stays level). The
    dive's saturated, statically unstable flight into dense air amplifies any difference: the
    schedule's last-digit change (DOP853 -> compiled RK4, 1.6e-9 relative) moved this time from
    10.02 s; it is pinned here as a regression value, not as physics."""
    s = load_scenario('nominal', ['initial.flight_path_deg=-60', 'initial.trim=false',
                                  'initial.alpha_deg=3', 'design.flight_path_deg=0'])
    with pytest.raises(LoopFailure) as err:
        simulate(s, 'adrc', tmp_path / 'bag')
    text = str(err.value)
    assert '\n' not in text and 'left the US Standard Atmosphere 1976 table' in text
    assert 'stopped after t = 10.86 s' in text and 'bag closed up to t = 10.86 s' in text
    run = load_run(tmp_path / 'bag')
    assert len(run.t_s) == 1087 and run.t_s[-1] == pytest.approx(10.86)
