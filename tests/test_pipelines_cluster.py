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
