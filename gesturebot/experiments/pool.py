"""One way to run experiment work on several cores: a process pool (the one helper).

Each task is independent and seeded, so results do not depend on how many run at once.
Processes are *spawned* (not forked), everywhere: a fresh interpreter per worker imports
what it needs, so no lock held by a thread of the parent (numba's, SQLite's, the engine's
pool) is ever copied into a child — the same on Linux, macOS and Windows.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

__all__ = ["pool_map"]


def _profiled(fn: Callable[..., Any], args: tuple, path: str) -> Any:
    """``fn(*args)`` under cProfile, its profile dumped to ``path`` (pstats format)."""
    import cProfile

    prof = cProfile.Profile()
    try:
        return prof.runcall(fn, *args)
    finally:
        prof.dump_stats(path)


def pool_map(tasks: Sequence[tuple[Callable[..., Any], tuple]], workers: int,
             progress: Callable[[int, int], None] | None = None,
             profile_dir: str | None = None) -> list[Any]:  # fmt: skip
    """``fn(*args)`` for each ``(fn, args)`` of ``tasks``, on up to ``workers`` spawned
    processes (in this process when ``workers`` ≤ 1 or there is one task); results in task
    order. ``progress(done, total)`` is called as tasks finish. ``fn`` and ``args`` must be
    picklable (module-level functions, plain values). With ``profile_dir``, each task run
    in another process runs under cProfile and leaves ``task<k>.prof`` there (merge them
    with :func:`merge_profiles`); tasks run here are the caller's to profile."""
    total = len(tasks)
    if profile_dir is not None and workers > 1 and total > 1:  # in-process: the caller's
        tasks = [(_profiled, (fn, args, os.path.join(profile_dir, f"task{k:04d}.prof")))
                 for k, (fn, args) in enumerate(tasks)]  # fmt: skip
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


def merge_profiles(paths: Sequence[str], out: str) -> Any:
    """The pstats profiles ``paths`` added into one, written to ``out``; returns the
    :class:`pstats.Stats` (open the file with ``python -m pstats`` or snakeviz)."""
    import pstats

    stats = pstats.Stats(paths[0])
    for path in paths[1:]:
        stats.add(path)
    stats.dump_stats(out)
    return stats
