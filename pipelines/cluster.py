"""Where the work runs: a local Dask cluster by default, any existing one by address.

``connect`` yields a :class:`distributed.Client`:

- ``scheduler="tcp://host:8786"``: an existing scheduler (``dask scheduler`` + ``dask worker``
  on a few machines, a ``dask-jobqueue`` or Kubernetes cluster whose ``scheduler_address``
  you pass on);
- ``scheduler_file="scheduler.json"``: the file ``dask scheduler --scheduler-file`` writes
  (the usual way on HPC batch systems);
- neither: a ``LocalCluster`` of worker *processes* (one thread each: the builders and PPO are
  CPU-bound and hold the GIL in places) that is closed on exit.

``drive`` waits on futures as they finish, with a progress bar, and turns every outcome into
a :class:`~pipelines.store.UnitRecord`: a unit that raised (after its retries) or whose
workers kept dying (``KilledWorker``) becomes a ``failed`` record; the others go on.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from pipelines.errors import ClusterError
from pipelines.store import ResultStore, UnitRecord

__all__ = ["connect", "describe", "drive", "worker_hosts"]

logger = logging.getLogger(__name__)

Say = Callable[[str], None]


def _distributed() -> Any:
    """The ``distributed`` module, untyped (its partial annotations fail mypy strict)."""
    import importlib

    return importlib.import_module("distributed")


#: The Dask config entry for the ``MALLOC_TRIM_THRESHOLD_`` Dask's nanny gives every worker.
NANNY_MALLOC_KEY = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"
#: Dask's statistical profiler in each worker (on by default).
WORKER_PROFILER_KEY = "distributed.worker.profile.enabled"

#: Dask config under which the local cluster's workers start (docs/pipelines.md):
#:
#: - Dask's nanny gives every worker ``MALLOC_TRIM_THRESHOLD_=65536``; setting it at all turns
#:   off glibc's dynamic mmap threshold, so every allocation over 128 KiB is a fresh ``mmap``
#:   whose pages fault in one by one. A PPO update on two threads then took 60,000 page faults
#:   per minibatch and 2.4x the time, and a training in a worker ran at half the speed it runs
#:   at with the entry unset, on one thread or two. Unset (``None``), a worker keeps glibc's
#:   defaults, or the value the parent process has. (The nanny also sets its entries in the
#:   parent's ``os.environ``, for good, so a cluster started with Dask's defaults passes 65536
#:   on to every later one.)
#: - Dask's profiler wakes each worker's event loop every 10 ms to walk the stack of every
#:   running task, which takes the GIL from the training each time (and a core's share from
#:   the other worker on a small machine). Off, the dashboard's *Profile* page stays empty;
#:   nothing else changes.
LOCAL_WORKER_CONFIG: dict[str, Any] = {
    NANNY_MALLOC_KEY: None,
    WORKER_PROFILER_KEY: False,
}


def _quiet(_message: str) -> None:
    return None


@contextmanager
def connect(
    scheduler: str | None = None,
    *,
    scheduler_file: str | None = None,
    n_workers: int | None = None,
    threads_per_worker: int = 1,
    memory_limit: str | float | None = "auto",
    say: Say = _quiet,
) -> Iterator[Any]:
    """A Dask client for the run (see the module docstring).

    Args:
        scheduler: Address of an existing scheduler (``tcp://host:8786``).
        scheduler_file: A scheduler file of an existing scheduler.
        n_workers: Worker processes of the local cluster (default: the CPU count).
        threads_per_worker: Threads per local worker.
        memory_limit: Memory limit per local worker (Dask's spelling, ``"4GiB"``).
        say: Where to print the dashboard address and the cluster size.

    Yields:
        A connected ``distributed.Client``.

    Raises:
        ClusterError: No scheduler answers at the address.
    """
    dist = _distributed()
    Client, LocalCluster = dist.Client, dist.LocalCluster
    if scheduler is not None and scheduler_file is not None:
        raise ClusterError("give --scheduler or --scheduler-file, not both")
    if scheduler is not None or scheduler_file is not None:
        where = scheduler or scheduler_file
        try:
            client = Client(address=scheduler, scheduler_file=scheduler_file, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"no Dask scheduler at {where}: {exc}") from exc
        try:
            address = client.scheduler_info()["address"]
            say(f"scheduler {address}  dashboard {client.dashboard_link}")
            yield client
        finally:
            client.close()
        return
    workers = n_workers if n_workers is not None else max(1, os.cpu_count() or 1)
    import dask

    with dask.config.set(LOCAL_WORKER_CONFIG):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=threads_per_worker,
            processes=True,
            dashboard_address=":0",
            memory_limit=memory_limit,
        )
    try:
        client = Client(cluster)
        try:
            say(
                f"local Dask cluster: {workers} worker process(es) x {threads_per_worker} "
                f"thread(s)  dashboard {client.dashboard_link}"
            )
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def describe(client: Any) -> dict[str, Any]:
    """Scheduler address, dashboard and workers of a client, for the run manifest."""
    info = client.scheduler_info()
    workers = info.get("workers", {})
    return {
        "scheduler": info.get("address"),
        "dashboard": client.dashboard_link,
        "n_workers": len(workers),
        "threads": sum(int(w.get("nthreads", 0)) for w in workers.values()),
        "hosts": sorted({str(w.get("host")) for w in workers.values()}),
    }


def worker_hosts(client: Any) -> dict[str, list[str]]:
    """Worker addresses grouped by host (machine), sorted."""
    hosts: dict[str, list[str]] = {}
    for address, info in client.scheduler_info()["workers"].items():
        hosts.setdefault(str(info["host"]), []).append(str(address))
    return {h: sorted(a) for h, a in sorted(hosts.items())}


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    first = text[0] if text else ""
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def drive(
    client: Any,
    futures: Mapping[Any, tuple[str, str, str]],
    store: ResultStore,
    *,
    label: str = "units",
    progress: bool = True,
    on_record: Callable[[UnitRecord], None] | None = None,
    refill: Callable[[UnitRecord], Mapping[Any, tuple[str, str, str]]] | None = None,
    total: int | None = None,
) -> list[UnitRecord]:
    """Wait for futures as they finish and collect one record per unit.

    A future's result must be a :class:`UnitRecord` (the unit wrote it to the store itself).
    A future that raised, or lost its worker too many times, gets a ``failed`` record
    written here.

    Args:
        client: The client the futures belong to.
        futures: ``{future: (unit id, kind, key)}``.
        store: Where the failure records go.
        label: Progress bar label.
        progress: Show a progress bar (rich, on stderr).
        on_record: Called with each record as it arrives.
        refill: Called with each record as it arrives; the futures it returns (same form as
            ``futures``) are waited for too (work submitted as earlier work finishes).
        total: Units the progress bar counts (default: ``len(futures)``).

    Returns:
        The records, in the order the units finished.
    """
    as_completed = _distributed().as_completed
    _ = client
    records: list[UnitRecord] = []
    if not futures:
        return records
    meta = dict(futures)
    with _bar(label, total or len(meta), enabled=progress) as advance:
        pending = as_completed(list(meta))
        for future in pending:
            unit_id, kind, key = meta.pop(future)
            try:
                record = future.result()
                if not isinstance(record, UnitRecord):
                    raise TypeError(f"unit {unit_id} returned {type(record).__name__}")
            except Exception as exc:  # the unit failed for good: record it, go on
                logger.warning("unit %s failed: %s", unit_id, _one_line(exc))
                record = UnitRecord(unit_id, kind, key, "failed", error=_one_line(exc))
                store.put(record)
            records.append(record)
            if on_record is not None:
                on_record(record)
            advance(record)
            if refill is not None:
                for more, unit in refill(record).items():
                    meta[more] = unit
                    pending.add(more)
    return records


@contextmanager
def _bar(label: str, total: int, *, enabled: bool) -> Iterator[Callable[[UnitRecord], None]]:
    if not enabled:
        yield lambda _record: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn(f"[bold]{label}[/]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
    ) as bar:
        task = bar.add_task("", total=total)
        failed = 0

        def advance(record: UnitRecord) -> None:
            nonlocal failed
            failed += record.status == "failed"
            note = f"last {record.unit_id}" + (f", {failed} failed" if failed else "")
            bar.update(task, advance=1, description=note)

        yield advance
