"""Page faults of memory a process frees and takes again (a PPO minibatch's, in miniature).

:func:`reused_buffer_faults` takes a 16 MiB buffer, touches every page and gives it back, ten
times after two warm-up rounds, and returns the minor page faults per round: about 4,096 when
every round maps its pages afresh, near 0 when malloc reuses the freed memory. Used in a Dask
worker (``tests/test_pipelines_cluster.py``) and in a fresh process (``tests/test_heap.py``).
"""

from __future__ import annotations

import ctypes
import resource
import threading

__all__ = ["SIZE", "reused_buffer_faults", "reused_buffer_faults_on_thread"]

#: Bytes of the reused buffer.
SIZE = 16 << 20


def reused_buffer_faults() -> float:
    """Minor page faults per round of the buffer taken, touched and freed (this thread)."""
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]

    def once() -> None:
        buf = libc.malloc(SIZE)
        ctypes.memset(buf, 1, SIZE)  # touch every page
        libc.free(buf)

    once()
    once()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(10):
        once()
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10


def reused_buffer_faults_on_thread() -> float:
    """:func:`reused_buffer_faults` on a new thread (glibc gives it an arena of its own)."""
    out: list[float] = []
    thread = threading.Thread(target=lambda: out.append(reused_buffer_faults()))
    thread.start()
    thread.join()
    return out[0]
