"""Work split over processes with results in task order: what selection and the scripted burn-in share.

Spawned processes (no state inherited from a parent that may hold a PyBullet client or torch threads), one
torch thread each, and never more tasks handed out than are running, so that Ctrl-C, a failure, or a caller
that has what it needs (``close`` on the iterator) cancels everything not yet started.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from itertools import islice
from multiprocessing import get_context
from typing import Any


def one_torch_thread() -> None:
    """Scoring and collection are small networks: more threads only contend for the cores."""
    import torch

    torch.set_num_threads(1)


def ordered_map(function: Callable[..., Any], tasks: Iterable[tuple], workers: int, what: str) -> Iterator[Any]:
    """``function(*task)`` for each task, in task order; ``workers`` > 1: that many worker processes
    (``function`` must be a module-level function). ``what`` names the work in the error a dead worker gives."""
    if workers == 1:
        yield from (function(*task) for task in tasks)
        return
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                   initializer=one_torch_thread)
    queued = iter(tasks)
    running: deque = deque(executor.submit(function, *task) for task in islice(queued, workers))
    try:
        while running:
            result = running.popleft().result()
            running.extend(executor.submit(function, *task) for task in islice(queued, 1))
            yield result
    except BrokenProcessPool as error:
        raise ValueError(f"a {what} worker process died ({error}); rerun with --workers 1 to see why") from None
    finally:
        executor.shutdown(wait=True, cancel_futures=True)
