"""The Monte-Carlo runs on Dask (dask.distributed): a LocalCluster or a scheduler's address.

- Cluster: `scheduler=None` starts a LocalCluster of `workers` processes (default one per
  core), one thread each (the flight model is compiled Python holding the GIL); a
  `tcp://HOST:8786` address joins a running `dask scheduler` with its `dask worker`s.
- Workers: the shared problem (mission, terrain, voxels, limits) is scattered once to every
  worker; each worker loads the compiled flight model once, before its first task, through a
  worker plugin (so a worker that joins or is restarted mid-run is warmed too; numba's on-disk
  cache: `cache=True` kernels, compiled by the first process that needs them).
- Tasks: batches of consecutive seeds, sized so each worker gets about eight (load balance,
  a prompt --max-runtime) and a batch lasts long enough that Dask's ~1 ms per task is lost in
  it; each task may be retried `retries` times after an error.
- Results are keyed by seed: a batch recomputed after its worker died (Dask re-runs the tasks
  of a lost worker) or retried replaces nothing that is already there, so every seed counts
  exactly once.
- `max_runtime_s`: once passed, the runs not finished are cancelled and the outcome says so.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from gcs.validate.montecarlo import MonteCarloError, RunResult, run_seeds, warm_up
from gcs.validate.montecarlo_flight import FastProblem
from sim.scenario import Scenario

__all__ = ["DaskOutcome", "batch_size_for", "open_client", "run_dask"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, kw_only=True)
class DaskOutcome:
    results: dict[int, RunResult]
    stopped_early: bool
    scheduler: str
    workers: int
    batch_size: int
    tasks: int
    failed_tasks: int
    duplicates: int


def batch_size_for(runs: int, workers: int, per_worker: int = 8, most: int = 64) -> int:
    """Seeds per task: about `per_worker` tasks per worker, at most `most` seeds each."""
    return max(1, min(most, math.ceil(runs / max(1, workers * per_worker))))


def open_client(scheduler: str | None, workers: int | None) -> tuple[Any, Any]:
    """(client, cluster-or-None). A scheduler that does not answer is a MonteCarloError."""
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout="5s"), None  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError, ValueError) as exc:
            raise MonteCarloError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise MonteCarloError(f"--workers must be >= 1, got {n}")
    cluster = LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)  # fmt: skip
    return Client(cluster), cluster  # type: ignore[no-untyped-call]


def _warm_plugin() -> Any:
    """A WorkerPlugin whose setup loads the compiled flight model (once per worker process)."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class WarmUp(WorkerPlugin):
        def setup(self, worker: Any) -> None:
            del worker
            warm_up()

    return WarmUp()


def _batch(problem: FastProblem, scenario: Scenario, seeds: list[int]) -> list[dict[str, Any]]:
    return run_seeds(problem, scenario, seeds)


def run_dask(
    problem: FastProblem,
    scenario: Scenario,
    seeds: Sequence[int],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    max_runtime_s: float | None = None,
    batch_size: int | None = None,
    retries: int = 3,
    progress: Callable[[int, int], None] | None = None,
    on_result: Callable[[int, Any], None] | None = None,
    client: Any = None,
) -> DaskOutcome:
    """Run `seeds` on Dask (see the module docstring). `on_result(done, client)` is called
    after each finished batch (tests use it to kill a worker mid-run); `client` reuses an
    open client instead of starting a cluster."""
    from dask.distributed import TimeoutError as DaskTimeout
    from dask.distributed import wait

    own = client is None
    cluster = None
    if own:
        client, cluster = open_client(scheduler, workers)
    try:
        t0 = time.monotonic()
        info = client.scheduler_info(n_workers=-1)
        n_workers = max(1, len(info.get("workers", {})))
        client.register_plugin(_warm_plugin(), name="spray-gcs-warm-up")
        size = batch_size or batch_size_for(len(seeds), n_workers)
        shared = client.scatter(problem, broadcast=True, hash=False)
        shared_scenario = client.scatter(scenario, broadcast=True, hash=False)
        batches = [list(seeds[i : i + size]) for i in range(0, len(seeds), size)]
        token = f"{os.getpid()}-{time.time_ns()}"
        futures = {
            client.submit(_batch, shared, shared_scenario, b, retries=retries, pure=False,
                          key=f"montecarlo-{b[0]}-{b[-1]}-{token}"): b
            for b in batches
        }  # fmt: skip
        results: dict[int, RunResult] = {}
        duplicates = failed = 0
        pending = set(futures)
        stopped = False
        while pending:
            if max_runtime_s is not None and time.monotonic() - t0 > max_runtime_s:
                stopped = True
                client.cancel(list(pending))
                break
            try:
                finished, pending = wait(  # type: ignore[no-untyped-call]
                    pending, timeout=0.5, return_when="FIRST_COMPLETED"
                )
            except (DaskTimeout, TimeoutError):
                continue
            for future in finished:
                if future.status != "finished":
                    failed += 1
                    log.error("batch %s failed: %s", futures[future], future.exception())
                    continue
                for record in future.result():
                    seed = int(record["seed"])
                    if seed in results:
                        duplicates += 1
                        continue
                    results[seed] = RunResult.from_json(record)
                if progress is not None:
                    progress(len(results), len(seeds))
                if on_result is not None:
                    on_result(len(results), client)
        address = str(client.scheduler.address) if scheduler is None else scheduler
        return DaskOutcome(results=results, stopped_early=stopped, scheduler=address,
                           workers=n_workers, batch_size=size, tasks=len(batches),
                           failed_tasks=failed, duplicates=duplicates)  # fmt: skip
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
