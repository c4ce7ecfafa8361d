"""What must hold on every x86-64 CPU, checked here by switching numpy's SIMD code off.

numpy chooses its loops for exp, log, sin, ... by the CPU at run time (baseline x86-64-v2 code,
AVX2, AVX-512) and OpenBLAS its kernels; the last bits of what they compute differ from one CPU
to the next. The project's rule: bit-for-bit assertions only on what the compiled kernels
compute (numba compiles them itself, and they call the C library's math, not numpy's); what goes
through numpy's vectorised math, BLAS or scipy is compared with a stated tolerance. A child
Python runs with every numpy dispatch target disabled (``NPY_DISABLE_CPU_FEATURES``: the code an
x86-64-v2 CPU runs) and OpenBLAS on its Nehalem kernels (``OPENBLAS_CORETYPE``, which every CPU
numpy runs on has), and against this process:

* the US76 table rebuilt from ambiance is the shipped one: the grid bit for bit, the cells within
  the rounding bounds of hsv_plant.atmosphere (on an AVX-512 machine the child's cells do differ
  in their last bits; bit-for-bit equality failed on an AVX2-only EPYC);
* a short closed loop of each law (design schedule, trim, measurement noise, every kernel) gives
  the same trace bit for bit: nothing a run is made of goes through numpy's or BLAS's floating
  point. (The loop's code for another CPU is numba's concern: its kernels were seen identical
  compiled for Haswell and Sandybridge, which costs ~25 s of compilation, too much for a test.
  The C library is the one thing the kernels share with the CPU: glibc picks FMA or SSE2 forms
  of exp, sin, pow, ... at run time, so a CPU without FMA gets other last bits in a run; with
  those forms forced, GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA, the tests against shipped
  and pinned values still pass: none compares a run with one made on another machine.)
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from numpy._core._multiarray_umath import __cpu_dispatch__  # what numpy may choose at run time

from hsv_bringup.offline import run_trace
from hsv_bringup.scenario import load_scenario
from hsv_plant.atmosphere import atmosphere_table, table_change
from hsv_plant.atmosphere_kernels import load_atmosphere_table

CONTROLLERS = ('backstepping', 'adrc')
SETTINGS = ['duration_s=2.0', 'plant.pitch_noise_std_deg=0.01', 'plant.rate_noise_std_degps=0.02']

CHILD = '''
import json, sys
from pathlib import Path
import numpy as np
from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
from hsv_bringup.offline import run_trace
from hsv_bringup.scenario import load_scenario
from hsv_plant.atmosphere import build_table, save_table
out, controllers, settings = Path(sys.argv[1]), json.loads(sys.argv[2]), json.loads(sys.argv[3])
save_table(build_table(), out / "table.npz")
for c in controllers:
    np.save(out / f"{c}.npy", run_trace(load_scenario("disturbed", settings), c).trace)
print(json.dumps([name for name in __cpu_dispatch__ if __cpu_features__.get(name)]))
'''


@pytest.fixture(scope='module')
def child(tmp_path_factory):
    out = tmp_path_factory.mktemp('baseline_cpu')
    env = {**os.environ, 'NPY_DISABLE_CPU_FEATURES': ' '.join(__cpu_dispatch__),
           'OPENBLAS_CORETYPE': 'Nehalem'}
    proc = subprocess.run([sys.executable, '-c', CHILD, str(out), json.dumps(CONTROLLERS),
                           json.dumps(SETTINGS)], env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    enabled = json.loads(proc.stdout.strip().splitlines()[-1])
    assert enabled == [], f'numpy still dispatches to {enabled}: the child ran this CPU\'s code'
    return out


def test_the_rebuilt_table_is_the_shipped_one_with_numpys_baseline_code(child):
    change = table_change(load_atmosphere_table(child / 'table.npz', expect_sha256=None),
                          atmosphere_table())
    print(f'\nbaseline-numpy rebuild vs shipped: grid {change.grid_field or "identical"}, '
          f'largest change in a cell: ln rho {change.ln_rho:.1e}, a {change.sound_rel:.1e}')
    assert change.within_rounding(), change


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_a_run_is_the_same_bit_for_bit_with_numpys_baseline_code(child, controller):
    here = run_trace(load_scenario('disturbed', SETTINGS), controller)
    assert here.failure is None and here.trace.shape[0] == 201
    there = np.load(child / f'{controller}.npy')
    assert there.shape == here.trace.shape
    same = (there == here.trace) | (np.isnan(there) & np.isnan(here.trace))  # unused: NaN
    assert same.all(), (f'{int(np.sum(~same))} trace values differ: an input of the loop went '
                        'through numpy\'s SIMD math or BLAS')
