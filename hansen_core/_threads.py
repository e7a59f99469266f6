"""Work items on threads, each thread with its own copy of a problem.

The compiled sample loop releases the GIL, so threads run identifications in parallel; a
problem's loop reuses its work arrays, so each thread works on its own deep copy. Multi-start
(:mod:`hansen_core.multistart`) and the bootstrap (:mod:`hansen_core.bootstrap`) share this.
"""

from __future__ import annotations

import copy
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable, TypeVar

__all__ = ["map_on_copies"]

T = TypeVar("T")


def map_on_copies(problem: Any, items: int, work: Callable[[Any, int], T], jobs: int = 1, *,
                  progress: Callable[[int, int], Any] | None = None,
                  stop: Callable[[], bool] | None = None) -> list[tuple[int, T]]:
    """``[(k, work(problem_copy, k))]`` for k = 0 … items − 1, sorted by k, on ``jobs`` threads.

    ``progress(done, items)`` is called after each item from the calling thread (``jobs == 1``
    only); ``stop()``, when given, is asked before each item and ends the work early (the items
    done so far are returned). With ``jobs == 1`` the problem itself is used, no copy; with
    more, the first item runs alone first (it compiles what the others then share).
    """
    def chunk(indices: list[int]) -> list[tuple[int, T]]:
        own = problem if jobs == 1 else copy.deepcopy(problem)
        out: list[tuple[int, T]] = []
        for k in indices:
            if stop is not None and stop():
                break
            out.append((k, work(own, k)))
            if progress is not None and jobs == 1:
                progress(len(out), items)
        return out

    if jobs == 1 or items <= 1:
        return chunk(list(range(items)))
    # The first item runs alone, on this thread: it compiles every kernel signature the work
    # needs (on a fresh numba cache), which several threads compiling the same signature at
    # once trip over (numba's dispatcher asserts in _set_uuid; seen on a clean checkout).
    pairs = chunk([0])
    if not pairs:  # stopped before the first item
        return pairs
    rest = list(range(1, items))
    parts = [rest[i::jobs] for i in range(jobs)]
    with ThreadPoolExecutor(jobs) as pool:
        pairs += [p for part in pool.map(chunk, parts) for p in part]
    return sorted(pairs, key=lambda kv: kv[0])
