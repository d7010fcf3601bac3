"""One way to fly many independent jobs (episodes, replays): in this process or in spawned
worker processes, with a progress bar, results in the jobs' order."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any, TypeVar

T = TypeVar("T")


def run_jobs(
    fn: Callable[[Any], T],
    jobs: Sequence[Any],
    workers: int = 1,
    desc: str = "",
    unit: str = "job",
    progress: bool = True,
    pool: Executor | None = None,
    sizes: Sequence[int] | None = None,
) -> list[T]:
    """``[fn(job) for job in jobs]``, in ``workers`` spawned processes when > 1 (spawned, not
    forked: a parent that has started torch's threads, e.g. with a loaded policy, would
    deadlock forked workers), or in ``pool`` when given (kept across calls by a caller that
    maps often); a tqdm progress bar over the jobs when ``progress``, each job counting
    ``sizes[k]`` units where given (e.g. the episodes a job flies; default 1 each). ``fn`` and
    the jobs must be picklable for workers.

    Raises:
        ValueError: ``sizes`` not one per job.
    """
    if sizes is not None and len(sizes) != len(jobs):
        raise ValueError(f"sizes must give one size per job ({len(jobs)}), got {len(sizes)}")
    weights = list(sizes) if sizes is not None else [1] * len(jobs)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(weights), desc=desc, unit=unit)
    results: list[T] = []

    def collect(items: Iterable[T]) -> None:
        for r in items:
            if bar is not None:
                bar.update(weights[len(results)])
            results.append(r)

    try:
        if pool is not None:
            collect(pool.map(fn, jobs))
        elif workers <= 1:
            collect(fn(job) for job in jobs)
        else:
            with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as p:
                collect(p.map(fn, jobs))
    finally:
        if bar is not None:
            bar.close()
    return results
