"""Section ``profile`` of scripts/bench.py: where a step of the compiled loop goes (prints
numbers, asserts nothing).

The loop kernel (run_loop, no trace) against its parts, each timed alone in a compiled loop
over the same samples of a recorded run (the bench's scenario and law): the plant's sample
and its step (RK4) chained through the state as in the loop (so their latency counts, as it
does there), the reference, the observer, the law's kernel through its slot, b0 and the
metrics, fed the run's own values; and the transcendental functions the plant calls (libm's
exp, sin and sincos, each chained on its own result), with the number of calls a step. Each
part calls the project's kernels (this file holds no equation) on borrowed views of the
loop's parameters, as run_loop does. Every figure is the min /
median of REPEAT, each the mean over PASSES passes of the run's samples (one call from Python
a figure: numba's typing of the arguments is paid once per figure, not per sample).
"""
from __future__ import annotations

import math
import statistics
import time

import numpy as np

REPEAT = 5
PASSES = 10


def _stats(xs):
    return f'{min(xs):.1f} / {statistics.median(xs):.1f}'


def profile_section(scenario_name: str, law: str) -> None:
    from numba import njit

    from hsv_bringup import loop as L
    from hsv_bringup.metrics import metrics_accumulate, metrics_init
    from hsv_bringup.offline import run_trace
    from hsv_bringup.scenario import load_scenario, node_configs
    from hsv_controller.law import LawInputs
    from hsv_eso import kernels as EK
    from hsv_msgs_py.kernels import b0_radps2, borrowed, seconds
    from hsv_plant import kernels as PK
    from hsv_reference.kernels import reference_sample

    s = load_scenario(scenario_name)
    lp = L.compile_run(node_configs(s, law))
    n = lp.final_step + 1
    tr = run_trace(s, law).trace                  # the run's own values, one row a sample
    col = {c: j for j, c in enumerate(L.trace_columns(tuple(
        f'x{i}' for i in range(tr.shape[1] - L.N_TRACE))))}
    pitch = np.ascontiguousarray(tr[:, col['measured.pitch_measured_rad']])
    fin = np.ascontiguousarray(tr[:, col['measured.fin_applied_rad']])
    qbar = np.ascontiguousarray(tr[:, col['true.dynamic_pressure_pa']])
    inputs = np.ascontiguousarray(tr[:, [col[c] for c in (
        'reference.phi_r_rad', 'reference.phi_r_dot_radps', 'reference.phi_r_ddot_radps2',
        'measured.pitch_measured_rad', 'measured.pitch_rate_measured_radps',
        'estimate.x1_hat_rad', 'estimate.x2_hat_radps', 'estimate.f_hat_radps2',
        'estimate.b0_radps2')]])
    dt = seconds(lp.sample_time_ns)

    @njit
    def whole(lp, passes):
        acc = 0.0
        for _ in range(passes):
            ls, _st = L.run_loop(lp, L.loop_init(lp), L.law_work(lp), lp.final_step,
                                 np.zeros((0, L.N_TRACE)), np.zeros(0), 1)
            acc += ls.acc.sum_e2_deg2
        return acc

    @njit
    def plant(lp, fin, passes):                   # sample + step, chained through the state
        lp = borrowed(lp)                         # as run_loop does
        acc = 0.0
        for _ in range(passes):
            st = lp.initial
            for k in range(fin.shape[0] - 1):
                smp, status, fr = PK.plant_sample_forces(lp.plant, st, 0.0, 0.0)
                st, status = PK.plant_step_from(lp.plant, st, fin[k + 1], fr, True)
                acc += smp.mach
        return acc

    @njit
    def reference(lp, n, passes):
        lp = borrowed(lp)                         # as run_loop does
        acc = 0.0
        for _ in range(passes):
            for k in range(n):
                a, b, c = reference_sample(lp.reference, seconds(k * lp.sample_time_ns))
                acc += a + b + c
        return acc

    @njit
    def observer(lp, pitch, fin, qbar, passes):   # b0 and the ESO, chained through its state
        lp = borrowed(lp)                         # as run_loop does
        acc = 0.0
        for _ in range(passes):
            e = EK.eso_init(lp.eso_init_mode, 0.0, 0.0, 0.0, pitch[0], 0.0)
            for k in range(1, pitch.shape[0]):
                b0 = b0_radps2(lp.b0, seconds(k * lp.sample_time_ns), qbar[k])
                e, _st = EK.eso_step(lp.eso, e, pitch[k], fin[k], b0)
                acc += e.f_hat_radps2
        return acc

    @njit
    def law_slot(lp, inputs, dt, passes):          # the law's kernel through its slot
        lp = borrowed(lp)                         # as run_loop does
        acc = 0.0
        for _ in range(passes):
            w = borrowed(L.law_work(lp))
            for k in range(inputs.shape[0]):
                r = inputs[k]
                u = LawInputs(seconds(k * lp.sample_time_ns), r[0], r[1], r[2], r[3], r[4],
                              r[5], r[6], r[7], r[8], dt)
                acc += lp.law(lp.law_params, w.law_state, u, w.internals)
        return acc

    @njit
    def metrics(lp, pitch, fin, passes):
        lp = borrowed(lp)                         # as run_loop does
        acc = 0.0
        for _ in range(passes):
            m = metrics_init()
            for k in range(pitch.shape[0]):
                m = metrics_accumulate(m, k * 0.01, pitch[k] + 1e-3, pitch[k], fin[k], 0.1,
                                       0.1, lp.plant.fin_limit_rad, 0.05, 15.0, 33000.0, lp.box)
            acc += m.sum_e2_deg2
        return acc

    @njit
    def exp_chain(n):
        x = 1.0
        for _ in range(n):
            x = math.exp(-x) + 1.0
        return x

    @njit
    def sin_chain(n):
        x = 1.0
        for _ in range(n):
            x = math.sin(x) + 1.0
        return x

    @njit
    def sincos_chain(n):                          # LLVM makes one sincos call of the pair
        x = 1.0
        for _ in range(n):
            x = math.sin(x) + math.cos(x)
        return x

    parts = {
        'loop kernel (run_loop)': lambda: whole(lp, PASSES),
        'plant: sample + RK4 step (chained)': lambda: plant(lp, fin, PASSES),
        'reference': lambda: reference(lp, n, PASSES),
        'observer: b0 + ESO step (chained)': lambda: observer(lp, pitch, fin, qbar, PASSES),
        f'law kernel {law} (slot)': lambda: law_slot(lp, inputs, dt, PASSES),
        'metrics accumulator': lambda: metrics(lp, pitch, fin, PASSES),
    }
    calls = {'exp': (exp_chain, 4), 'sin': (sin_chain, 3), 'sin + cos (sincos)': (sincos_chain, 4)}
    for f in parts.values():
        f()                                        # compile
    for f, _ in calls.values():
        f(10)
    got = {k: [] for k in [*parts, *calls]}
    for _ in range(REPEAT):
        for name, f in parts.items():
            t0 = time.thread_time()
            f()
            got[name].append(1e9 * (time.thread_time() - t0) / (PASSES * n))
        for name, (f, _) in calls.items():
            t0 = time.thread_time()
            f(PASSES * n)
            got[name].append(1e9 * (time.thread_time() - t0) / (PASSES * n))
    print(f'\n## profile: a step of the compiled loop ({scenario_name}, {law}, {n} samples; '
          'ns a sample, CPU time of this thread, min / median of '
          f'{REPEAT})', flush=True)
    total = [0.0] * REPEAT
    for name in parts:
        print(f'  {name:<40} {_stats(got[name])}')
        if name != 'loop kernel (run_loop)':
            total = [t + x for t, x in zip(total, got[name])]
    print(f'  {"sum of the parts":<40} {_stats(total)}')
    libm = [0.0] * REPEAT
    for name, (_f, per_step) in calls.items():
        print(f'  libm {name:<35} {_stats(got[name])} a call (latency), {per_step} calls a step')
        libm = [t + per_step * x for t, x in zip(libm, got[name])]
    print(f'  {"libm calls of the plant a step":<40} {_stats(libm)} (the bound of the plant '
          'without changing its numbers)')
