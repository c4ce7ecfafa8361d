"""Fill numba's on-disk cache with every kernel the product runs (``python -m hsv_bringup.warm``).

``scripts/bootstrap.sh`` runs this once after installing, so that no node, offline run or batch
compiles on first use (each kernel is ``cache=True``; the cache sits beside the sources, in
``__pycache__``). A second call only loads the cache. Prints the wall time it took.
"""
from __future__ import annotations

import sys
import time


def warm() -> float:
    """Compile (or load) the node cores of the shipped laws, the offline loop and the batch
    engine."""
    t0 = time.perf_counter()
    from pathlib import Path

    import numpy as np

    from hsv_bag.mcap_scan import scan_messages
    from hsv_bringup.graph import GraphOptions, node_parameters, warm_kernels
    from hsv_bringup.loop import batch_list, compile_run, run_batch
    from hsv_bringup.metrics import true_lumped_disturbance
    from hsv_bringup.offline import run_trace
    from hsv_bringup.scenario import load_scenario, node_configs

    scan_messages(np.zeros(0, np.uint8), np.zeros(256, np.bool_))    # the bag reader
    true_lumped_disturbance(*(np.zeros(1),) * 3)         # the metrics' f of a recorded run
    scenario = load_scenario('nominal', ['duration_s=0.05'])
    from hsv_controller.registry import SHIPPED
    for controller in SHIPPED:
        warm_kernels(node_parameters(scenario, controller, Path('warm'), GraphOptions()))
        run_trace(scenario, controller)
        c = node_configs(scenario, controller)
        run_batch(batch_list([compile_run(c)]), 1, 1)
    return time.perf_counter() - t0


def main() -> int:
    wall_s = warm()
    print(f'hsv-warm: kernels compiled or loaded in {wall_s:.1f} s', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
