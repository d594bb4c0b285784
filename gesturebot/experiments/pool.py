"""One way to run experiment work on several cores: a process pool (the one helper).

Each task is independent and seeded, so results do not depend on how many run at once.
Processes are *spawned* (not forked), everywhere: a fresh interpreter per worker imports
what it needs, so no lock held by a thread of the parent (numba's, SQLite's, the engine's
pool) is ever copied into a child — the same on Linux, macOS and Windows.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

__all__ = ["pool_map"]


def pool_map(tasks: Sequence[tuple[Callable[..., Any], tuple]], workers: int,
             progress: Callable[[int, int], None] | None = None) -> list[Any]:  # fmt: skip
    """``fn(*args)`` for each ``(fn, args)`` of ``tasks``, on up to ``workers`` spawned
    processes (in this process when ``workers`` ≤ 1 or there is one task); results in task
    order. ``progress(done, total)`` is called as tasks finish. ``fn`` and ``args`` must be
    picklable (module-level functions, plain values)."""
    total = len(tasks)
    if workers <= 1 or total <= 1:
        out = []
        for k, (fn, args) in enumerate(tasks):
            out.append(fn(*args))
            if progress:
                progress(k + 1, total)
        return out
    results: list[Any] = [None] * total
    with ProcessPoolExecutor(min(workers, total), mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(fn, *args): k for k, (fn, args) in enumerate(tasks)}
        for done, fut in enumerate(as_completed(futures), start=1):
            results[futures[fut]] = fut.result()
            if progress:
                progress(done, total)
    return results
