"""The local Dask cluster's workers: what they inherit, and what that costs them."""

from __future__ import annotations

import os
import platform

import pytest


def _worker_malloc() -> tuple[str | None, float]:
    """In a worker: its ``MALLOC_TRIM_THRESHOLD_``, and the page faults of one 16 MiB buffer
    taken and given back again and again (a PPO minibatch's activations, in miniature)."""
    import ctypes
    import resource

    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    size = 16 << 20

    def once() -> None:
        buf = libc.malloc(size)
        ctypes.memset(buf, 1, size)  # touch every page
        libc.free(buf)

    once()
    once()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(10):
        once()
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10
    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), faults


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
