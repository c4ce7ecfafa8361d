"""A Dask campaign's plan, sent to each worker once (ROS-free; imported only with Dask).

:func:`hsv_studies.campaign_exec.run_dask` registers a :class:`PlanPlugin` with the plan's key:
Dask installs a worker plugin on every worker of the cluster when it is registered, and on
every worker that joins later as it registers with the scheduler, before that worker takes a
task. Each chunk's task (:func:`run_chunk_of`) names the plan instead of carrying it, and has
no dependency: the scheduler places the chunks as it would any independent task. The campaign
removes its plugin when it ends, fails or is interrupted; one killed outright leaves it on the
scheduler (its plan's few kB) until the scheduler restarts.

Why not ``client.scatter(key, broadcast=True)`` or a plan task the chunks depend on: a task
with a dependency may only go to a worker that holds it (``distributed.scheduler.
decide_worker``), so when a campaign has few chunks beside the cluster's threads (Dask then
does not queue them) they all go to the plan's holders and wait for work stealing to spread
them; and scattered data is lost with the last worker that holds it, which cancels every chunk
still to run (a worker that joins later does fetch it from a peer while one holds it).
"""
from __future__ import annotations

import uuid
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from hsv_msgs_py.config import ConfigError
from hsv_studies.chunks import run_chunk

_KEYS: dict[str, str] = {}      # on a worker: plugin name -> Plan.key() (PlanPlugin.setup)


class PlanPlugin(WorkerPlugin):
    """Holds a plan's key on every worker while it is registered."""

    def __init__(self, plan_key: str) -> None:
        self.plan_key = plan_key
        self.name = f'hsv-plan-{uuid.uuid4().hex}'    # one a campaign: two never share one

    def setup(self, worker: Any) -> None:
        _KEYS[self.name] = self.plan_key

    def teardown(self, worker: Any) -> None:
        _KEYS.pop(self.name, None)


def run_chunk_of(name: str, runs: list[int], threads: int | None) -> dict[str, Any]:
    """On a worker: :func:`~hsv_studies.chunks.run_chunk` of the plan that the plugin ``name``
    put there (each worker parses it once: run_chunk's cache)."""
    key = _KEYS.get(name)
    if key is None:                  # its campaign removed it: a task left over from it
        raise ConfigError(f'this worker holds no plan {name}')
    return run_chunk(key, runs, threads)
