"""Episodes in worker processes with a progress bar: the one pool the CLI commands share.

Workers are spawned (not forked: PyBullet and torch state must not be copied) and run torch on
one thread each, so that W workers use W cores.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import torch
from tqdm import tqdm


def single_threaded() -> None:
    """Worker initialiser: the pool is the parallelism, not torch's intra-op threads."""

    torch.set_num_threads(1)


def parallel_map(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int,
    desc: str = "",
    progress: bool = True,
    ordered: bool = True,
) -> Iterator[Any]:
    """Yield ``fn(job)`` for every job, from ``workers`` processes (in this one if <= 1)."""
    with tqdm(total=len(jobs), desc=desc, unit="ep", disable=not progress) as bar:
        if workers <= 1 or len(jobs) <= 1:
            for job in jobs:
                yield fn(job)
                bar.update()
            return
        with mp.get_context("spawn").Pool(
            min(workers, len(jobs)), initializer=single_threaded
        ) as pool:
            results = pool.imap(fn, jobs) if ordered else pool.imap_unordered(fn, jobs)
            for result in results:
                yield result
                bar.update()
