"""Tasks that stay on the worker they were sent to: a scheduler plugin against work stealing.

The ablation sends each training to a worker that has a thread no other training holds
(``pipelines.ablation``). That worker may still be flying a short episode, so the training
waits in its queue for a few seconds, and there Dask's work stealing can take it: a worker
running a training looks idle to the scheduler whenever the training's expected duration is
short (its variant's first training, whose duration Dask does not know yet and takes as
0.5 s, or one that runs longer than its variant's average), and a training has no
dependencies, so it is the cheapest task to move. Stolen, it waits on that worker for the
whole of the other training while the worker it was sent to flies episodes and then idles.

:class:`PinnedTasks` takes tasks of a key prefix out of the stealing extension's candidates
each time one is sent to a worker. Everything else (the episodes) is stolen as before, and a
pinned task whose worker dies is rescheduled by Dask as any other (its placement is a loose
restriction).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from distributed.diagnostics.plugin import SchedulerPlugin

__all__ = ["PinnedTasks", "pinned"]

logger = logging.getLogger(__name__)


class PinnedTasks(SchedulerPlugin):
    """Scheduler plugin: tasks whose key starts with ``prefix`` are never stolen.

    Args:
        prefix: Key prefix of the tasks to pin (the ablation's: ``"train-"``).
    """

    name = "firetwin-pinned-tasks"

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.scheduler: Any = None

    async def start(self, scheduler: Any) -> None:
        """Keep the scheduler, whose stealing extension :meth:`transition` edits."""
        self.scheduler = scheduler

    def transition(self, key: Any, start: str, finish: str, *args: Any, **kwargs: Any) -> None:
        """On ``processing`` (after the stealing extension listed the task): unlist it."""
        if finish != "processing" or not str(key).startswith(self.prefix):
            return
        stealing = self.scheduler.extensions.get("stealing")
        ts = self.scheduler.tasks.get(key)
        if stealing is None or ts is None:  # work stealing off: nothing to undo
            return
        stealing.remove_key_from_stealable(ts)
        for waiting in stealing.unknown_durations.values():  # else re-listed once known
            waiting.discard(ts)


@contextmanager
def pinned(client: Any, prefix: str) -> Iterator[bool]:
    """Pin ``prefix`` tasks on ``client``'s scheduler for the block; yields whether it could.

    A scheduler that cannot load the plugin (one without this package) is used as it is,
    with a warning: the work is the same, only a training may wait behind another.
    """
    try:
        client.register_plugin(PinnedTasks(prefix), name=PinnedTasks.name)
    except Exception as exc:  # the scheduler could not unpickle or start it
        logger.warning(
            "work stealing may move %s* tasks: the scheduler did not take the plugin (%s)",
            prefix,
            exc,
        )
        yield False
        return
    try:
        yield True
    finally:
        try:
            client.unregister_scheduler_plugin(PinnedTasks.name)
        except Exception as exc:  # a scheduler gone at the end: nothing left to unpin
            logger.debug("could not unregister %s: %s", PinnedTasks.name, exc)
