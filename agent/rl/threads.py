"""Threads of the learner: torch's thread count per call, and pools of one-thread workers.

On two cores small torch calls run faster on one OpenMP thread than on two (waking the second
costs more than it saves), while work that splits into independent halves runs fastest as two
one-thread halves at once: :func:`inference_threads` narrows torch to ``n`` threads for the
gradient-free calls inside it, and :func:`single_threaded_pool` / :func:`shared_pool` give the
threads that run such halves (the vectorised envs of :mod:`agent.rl.vec`, the feature
extractor's minibatch halves in :mod:`agent.rl.policies`).

``torch.set_num_threads`` in a thread sets that thread's OpenMP team size and also the value
threads started later take; the pools put the caller's value back once their threads have
taken theirs, so the caller keeps its threads.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import torch

__all__ = ["inference_threads", "shared_pool", "single_threaded_pool"]

_shared: dict[int, ThreadPoolExecutor] = {}
_shared_lock = threading.Lock()


@contextlib.contextmanager
def inference_threads(n: int) -> Iterator[None]:
    """At most ``n`` torch threads inside, when no gradient is being recorded."""
    before = torch.get_num_threads()
    if torch.is_grad_enabled() or before <= n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def single_threaded_pool(n: int, name: str) -> ThreadPoolExecutor:
    """``n`` started threads that each render and run torch on one thread.

    Args:
        n: Threads.
        name: Prefix of the threads' names.
    """
    from agent.render.renderer import set_num_threads

    caller = torch.get_num_threads()
    ready = threading.Barrier(n + 1)

    def _init() -> None:
        torch.get_num_threads()  # settle this thread's own torch thread count first ...
        torch.set_num_threads(1)  # ... then make it one
        set_num_threads(1, this_thread=True)
        ready.wait()

    pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix=name, initializer=_init)
    for _ in range(n):  # each submit while no thread is idle starts one more thread
        pool.submit(lambda: None)
    ready.wait()
    torch.set_num_threads(caller)
    return pool


def shared_pool(n: int) -> ThreadPoolExecutor:
    """This process's pool of ``n`` one-thread workers (made on first use, then kept)."""
    with _shared_lock:
        pool = _shared.get(n)
        if pool is None:
            pool = _shared[n] = single_threaded_pool(n, f"firetwin-learner{n}")
        return pool
