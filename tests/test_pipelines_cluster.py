"""The local Dask cluster: what its workers inherit and what that costs them; `drive`."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

import pytest


def _worker_malloc() -> tuple[str | None, float]:
    """In a worker: its ``MALLOC_TRIM_THRESHOLD_``, and the page faults of a reused buffer."""
    from tests.helpers.malloc_faults import reused_buffer_faults

    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), reused_buffer_faults()


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc only")
def test_local_workers_keep_glibcs_malloc_and_reuse_freed_memory(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from pipelines.cluster import connect

    # a nanny also sets its variables in the process that starts it, for good: start clean
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    with connect(n_workers=1) as client:
        ((trim, faults),) = client.run(_worker_malloc).values()
    # Dask's nanny would set 65536, which turns glibc's dynamic mmap threshold off: then every
    # round maps its 4,096 pages afresh and faults on each of them
    assert trim is None
    assert faults < 256, f"{faults:.0f} page faults per reused 16 MiB buffer"


def _busy(seconds: float) -> int:
    """Python work for ``seconds`` (what Dask's profiler would sample)."""
    import time

    end, n = time.perf_counter() + seconds, 0
    while time.perf_counter() < end:
        n += 1
    return n


def test_local_workers_run_no_statistical_profiler() -> None:
    """Dask's profiler takes the GIL from a training 100 times a second; the local cluster's
    workers start without it, so a task leaves no samples behind."""
    import dask
    from distributed import LocalCluster

    from pipelines.cluster import LOCAL_WORKER_CONFIG, WORKER_PROFILER_KEY, connect

    with connect(n_workers=1) as client:
        assert client.submit(_busy, 1.5, pure=False).result() > 0  # past a profile cycle (1 s)
        assert client.profile()["count"] == 0
        (on,) = client.run(lambda dask_worker: "profile" in dask_worker.periodic_callbacks).values()
        assert on is False
    # the same task in a worker with Dask's profiler on is sampled: the check above can fail.
    # (Only that entry at Dask's default: the nanny's malloc entry would also be written into
    # this process's os.environ for good, and every later cluster of the session inherit it.)
    with dask.config.set({**LOCAL_WORKER_CONFIG, WORKER_PROFILER_KEY: True}):
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0")
    with cluster, cluster.get_client() as client:
        client.submit(_busy, 1.5, pure=False).result()
        assert client.profile()["count"] > 0


def _unit(unit_id: str, fail: bool = False) -> object:
    from pipelines.store import UnitRecord

    if fail:
        raise ValueError(f"{unit_id} broke")
    return UnitRecord(unit_id, "train", f"key-{unit_id}", "ok")


def test_drive_waits_for_the_work_its_refill_submits(tmp_path: Path) -> None:
    """A unit's record can submit the next units (the ablation's trainings, one per free
    thread); `drive` waits for those too, and records a failed one in the store."""
    from distributed import Client

    from pipelines.cluster import drive
    from pipelines.store import ResultStore

    store = ResultStore(tmp_path)
    local = {"processes": False, "n_workers": 1, "threads_per_worker": 1, "dashboard_address": None}
    with Client(**local) as client:  # type: ignore[no-untyped-call]
        chain = {"a": ("b", False), "b": ("c", True)}
        seen: list[str] = []

        def refill(record: Any) -> dict[Any, tuple[str, str, str]]:
            seen.append(record.unit_id)
            if record.unit_id not in chain:
                return {}
            nxt, fail = chain[record.unit_id]
            fut = client.submit(_unit, nxt, fail, pure=False)
            return {fut: (nxt, "train", f"key-{nxt}")}

        first = client.submit(_unit, "a", pure=False)
        records = drive(
            client, {first: ("a", "train", "key-a")}, store, progress=False, refill=refill
        )
    assert [(r.unit_id, r.status) for r in records] == [("a", "ok"), ("b", "ok"), ("c", "failed")]
    assert seen == ["a", "b", "c"]
    failed = store.get("c")
    assert failed is not None
    assert failed.error == "ValueError: c broke"


def _sleep_then_where(seconds: float) -> str:
    import time

    from distributed import get_worker

    time.sleep(seconds)
    return str(get_worker().address)


def _steal_requests(dask_scheduler: Any) -> list[str]:
    """On the scheduler: run one work-stealing pass now; the keys it has asked to move."""
    stealing = dask_scheduler.extensions["stealing"]
    stealing.balance()  # what its periodic callback (every second) does
    keys: list[str] = []
    for _time, event in dask_scheduler.get_events("stealing"):
        if event[0] == "request":
            keys += [str(entry[2]) for entry in event[1]]
    return keys


def _where_a_queued_training_goes(pin: bool) -> tuple[str, list[str]]:
    """Worker A flies a 3-s episode with a training queued behind it for A; worker B runs a
    task of a prefix Dask has learnt takes 10 ms, but that takes 4 s (a training past its
    variant's average). One stealing pass; returns (A, what it asked to move) and checks
    where the training ran."""
    from distributed import Client

    from pipelines.pinning import pinned

    local = {"processes": False, "n_workers": 2, "threads_per_worker": 1, "dashboard_address": None}
    with Client(**local) as client:  # type: ignore[no-untyped-call]
        a, b = sorted(client.nthreads())
        for i in range(4):  # Dask learns: "quick" tasks take 10 ms, "episode" ones 3 s
            client.submit(_sleep_then_where, 0.01, key=f"quick-{i}", workers=[b]).result()
        client.submit(_sleep_then_where, 3.0, key="episode-0", workers=[a]).result()
        with pinned(client, "train-" if pin else "nothing-") as ok:
            assert ok
            episode = client.submit(_sleep_then_where, 3.0, key="episode-1", workers=[a])
            while not client.processing()[a]:
                pass
            on_b = client.submit(_sleep_then_where, 4.0, key="quick-long", workers=[b])
            while not client.processing()[b]:
                pass  # B now looks idle: its task's expected 10 ms against A's 3 s
            training = client.submit(
                _sleep_then_where, 0.1, key="train-x-s0", workers=[a], allow_other_workers=True
            )
            while "train-x-s0" not in client.processing()[a]:
                pass
            requests = client.run_on_scheduler(_steal_requests)
            ran = training.result()
            episode.result(), on_b.result()
        if pin:
            assert ran == a  # as soon as A's episode ended
    return a, requests


def test_a_training_sent_to_a_worker_is_not_stolen_by_a_busy_one() -> None:
    """Work stealing asks to move the queued training to B (where it would wait for B's
    task); with the ablation's trainings pinned, it leaves it on A."""
    _a, requests = _where_a_queued_training_goes(pin=False)
    assert requests == ["train-x-s0"]  # the scenario makes Dask steal it
    _a, requests = _where_a_queued_training_goes(pin=True)
    assert requests == []
