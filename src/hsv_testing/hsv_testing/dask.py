"""A Dask scheduler on 127.0.0.1 for the tests that need a cluster: started under the product's
process supervisor (:class:`hsv_bringup.supervisor.Supervisor`), its HTTP endpoint on loopback
too (``--no-dashboard`` alone would leave it on 0.0.0.0)."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

SCHEDULER = [sys.executable, '-m', 'distributed.cli.dask_scheduler']
WORKER = [sys.executable, '-m', 'distributed.cli.dask_worker']
START_S = 60.0                       # the scheduler writes its address file within this


def start_scheduler(sup: Any, directory: Path, name: str = 'scheduler') -> tuple[Any, str]:
    """(the scheduler's process, its address) once it listens; RuntimeError if it wrote no
    address file within START_S."""
    sched_file = Path(directory) / f'{name}.json'
    proc = sup.start(name, [*SCHEDULER, '--host', '127.0.0.1', '--port', '0',
                            '--dashboard-address', '127.0.0.1:0',
                            '--scheduler-file', str(sched_file)])
    deadline = time.monotonic() + START_S
    while not sched_file.exists():
        if time.monotonic() > deadline:
            raise RuntimeError(f'the Dask scheduler wrote no {sched_file} within {START_S:g} s')
        time.sleep(0.1)
    return proc, json.loads(sched_file.read_text())['address']
