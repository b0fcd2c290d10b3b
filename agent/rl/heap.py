"""The learner's heap: glibc's malloc told to keep the memory a PPO update frees and reuses.

Every minibatch of PPO's update allocates and frees tens of MiB: the images as floats, each
layer's activations and their gradients, on the learner's thread and on the one-thread
workers its extractor splits the batch over (:mod:`agent.rl.policies`). glibc serves a block
over its mmap threshold (128 KiB at first, then raised to the largest block freed) with a
fresh ``mmap``, and hands the free top of a heap back to the kernel past its trim threshold
(twice that); either way the next minibatch's memory comes back as new pages that fault in
one at a time, at about 4 µs a page on this project's 2-vCPU VM. Which blocks the dynamic
threshold catches depends on the order threads allocate in, so it changes between processes:
the same update on the same data took 17-1,600 faults in some processes and 100,000-380,000
in others, 0.3-1.0 s of system time in an update of 11-16 s on a loaded box
(``benchmarks/train.py`` measures the loop with and without this; docs/agent.md,
*Training*).

:func:`keep_heap` fixes both thresholds with ``mallopt``: blocks up to 32 MiB (glibc's ceiling
for the dynamic threshold, and half a thread arena's heap) come from the heap, and up to
1 GiB of free memory per arena stays with the process. It is process-wide and for the
process's life, as a ``MALLOC_*`` variable is, and it also overrides such a variable given at
start (Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_=65536``: docs/pipelines.md). What a training
frees is kept for its next update, so a process holds its peak heap, not its current one.
Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_heap"]

#: ``mallopt`` parameter numbers (glibc's ``malloc.h``).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

#: Blocks up to this size come from the heap (glibc's ``DEFAULT_MMAP_THRESHOLD_MAX``, 64-bit).
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Free memory at a heap's top kept by the process, per arena.
TRIM_THRESHOLD = 1024 * 1024 * 1024


@functools.cache
def keep_heap() -> bool:
    """Set this process's malloc thresholds (see the module docstring), once.

    Returns:
        Whether glibc took both settings (``False`` on another C library or platform).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
