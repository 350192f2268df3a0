"""The Monte-Carlo on a LocalCluster of 2 worker processes: the same records as the serial loop,
and every seed exactly once when a worker process is killed mid-run."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from typing import Any

import pytest
from montecarlo_helpers import tiny_problem

from gcs.validate.montecarlo import run_serial
from gcs.validate.montecarlo_dask import batch_size_for, run_dask
from sim.scenario import Dist, Scenario

distributed = pytest.importorskip("distributed")

SCENARIO = Scenario(wind_speed_m_s=Dist(kind="uniform", mean=3.0, spread=1.5),
                    wind_from_deg=Dist(kind="uniform", mean=270.0, spread=30.0),
                    gusts="light", gnss_h_m=0.3, baro_m=0.2,
                    battery_wh=Dist(kind="normal", mean=1300.0, spread=40.0))  # fmt: skip


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    import logging

    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)  # fmt: skip
    with Client(cluster) as c:
        yield c
    cluster.close()


def test_batches_are_sized_for_the_workers() -> None:
    assert batch_size_for(1000, 2) == 63
    assert batch_size_for(10, 2) == 1
    assert batch_size_for(100_000, 16) == 64


def test_dask_gives_the_serial_loop_records(client: Any) -> None:
    problem = tiny_problem()
    seeds = list(range(100, 112))
    serial, _ = run_serial(problem, SCENARIO, seeds)
    outcome = run_dask(problem, SCENARIO, seeds, client=client, batch_size=3)
    assert outcome.workers == 2 and outcome.tasks == 4 and not outcome.stopped_early
    assert sorted(outcome.results) == seeds
    for seed in seeds:
        assert outcome.results[seed].same_flight(serial[seed]), seed


def test_a_worker_killed_mid_run_loses_and_duplicates_nothing(client: Any) -> None:
    problem = tiny_problem(hold_s=4.0)
    seeds = list(range(24))
    killed: list[int] = []
    done_at_kill: list[int] = []

    def kill_one(done: int, c: Any) -> None:
        if killed:
            return
        done_at_kill.append(done)
        pids = c.run(os.getpid)  # {worker address: pid}
        busy = [addr for addr, tasks in c.processing().items() if tasks]
        victim = pids[busy[0]] if busy else next(iter(pids.values()))
        os.kill(victim, signal.SIGKILL)
        killed.append(victim)

    outcome = run_dask(problem, SCENARIO, seeds, client=client, batch_size=2, on_result=kill_one)
    assert killed, "no worker was killed"
    assert done_at_kill[0] < len(seeds) // 2  # killed mid-run
    assert sorted(outcome.results) == seeds  # every seed, exactly once (keys of a dict)
    assert outcome.failed_tasks == 0
    serial, _ = run_serial(problem, SCENARIO, seeds[:6])
    for seed in seeds[:6]:
        assert outcome.results[seed].same_flight(serial[seed])
    client.wait_for_workers(2, timeout=60)  # the nanny restarted the killed worker
    assert killed[0] not in client.run(os.getpid).values()


def test_max_runtime_on_dask_reports_what_finished(client: Any) -> None:
    problem = tiny_problem(hold_s=4.0)
    seeds = list(range(200, 400))
    outcome = run_dask(problem, SCENARIO, seeds, client=client, batch_size=2, max_runtime_s=1.5)
    assert outcome.stopped_early
    assert 0 < len(outcome.results) < len(seeds)
    assert set(outcome.results) <= set(seeds)
    first = min(outcome.results)
    (again,) = run_serial(problem, SCENARIO, [first])[0].values()
    assert outcome.results[first].same_flight(again)
