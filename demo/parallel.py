"""Episodes in worker processes with a progress bar: the one pool the CLI commands share.

Workers are spawned (not forked: PyBullet and torch state must not be copied) and run torch on
one thread each, so that W workers use W cores.

A worker can die without a word: the kernel's out-of-memory killer sends it SIGKILL, and the
job it ran goes with it. A ``multiprocessing.Pool`` then waits for that job's result for ever.
Here each worker is a one-process ``ProcessPoolExecutor`` that runs one job at a time, so a
dead worker breaks only its own executor, fails only the future of the job it ran, and names
that job: the job runs again in a new worker, and is given up if its worker dies a second time
(then it is probably what kills them, e.g. by the memory it takes).
"""

from __future__ import annotations

import multiprocessing as mp
from collections import Counter, deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import torch
from tqdm import tqdm

DEATHS_TO_GIVE_UP = 2  # a job whose worker died this many times is not run again


class WorkerLost(RuntimeError):
    """A job given up: the worker process running it died twice (killed by a signal)."""

    def __init__(self, job: Any) -> None:
        super().__init__(f"the worker process running {job!r} died {DEATHS_TO_GIVE_UP} times")
        self.job = job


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
    on_lost: Callable[[Any], Any] | None = None,
) -> Iterator[Any]:
    """Yield ``fn(job)`` for every job, from ``workers`` processes (in this one if <= 1), in
    the order of ``jobs`` or, unless ``ordered``, as they finish.

    A job whose worker process dies (SIGKILL from the out-of-memory killer, say) runs again in
    a new worker; if that one dies too, the job is given up: ``on_lost(job)`` is yielded in
    place of its result, or without ``on_lost`` :class:`WorkerLost` is raised. An exception
    ``fn`` raises is raised here, as are Ctrl-C and SIGTERM, which stop every worker.
    """
    with tqdm(total=len(jobs), desc=desc, unit="ep", disable=not progress) as bar:
        if workers <= 1 or len(jobs) <= 1:
            for job in jobs:
                yield fn(job)
                bar.update()
            return
        finished: dict[int, Any] = {}  # index -> result, until its turn comes (ordered)
        turn = 0
        for index, result in _run_in_workers(fn, jobs, min(workers, len(jobs)), on_lost):
            if not ordered:
                yield result
                bar.update()
                continue
            finished[index] = result
            while turn in finished:
                yield finished.pop(turn)
                bar.update()
                turn += 1


def _worker() -> ProcessPoolExecutor:
    """One spawned worker process running one job at a time."""
    return ProcessPoolExecutor(1, mp.get_context("spawn"), initializer=single_threaded)


def _stop(worker: ProcessPoolExecutor) -> None:
    """End ``worker`` now, as ``Pool.terminate`` did: a job it still runs (on Ctrl-C) is
    abandoned, not waited for. (``terminate_workers`` is public from Python 3.14 only.)"""
    processes = list((worker._processes or {}).values())
    worker.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


def _run_in_workers(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int,
    on_lost: Callable[[Any], Any] | None,
) -> Iterator[tuple[int, Any]]:
    """Yield (index, ``fn(job)``) as jobs finish; a job whose worker died is rerun in a new
    one, and given up (``on_lost`` or :class:`WorkerLost`) when it has died twice."""
    slots = [_worker() for _ in range(workers)]
    todo = deque(enumerate(jobs))
    running: dict[Future, tuple[int, int]] = {}  # future -> (slot, job index)
    deaths: Counter[int] = Counter()
    try:
        while todo or running:
            busy = {slot for slot, _ in running.values()}
            for slot in range(workers):
                if todo and slot not in busy:
                    index, job = todo.popleft()
                    running[slots[slot].submit(fn, job)] = (slot, index)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                slot, index = running.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool:  # its process died: so did the job it ran
                    _stop(slots[slot])
                    slots[slot] = _worker()
                    deaths[index] += 1
                    if deaths[index] < DEATHS_TO_GIVE_UP:
                        todo.appendleft((index, jobs[index]))
                        continue
                    if on_lost is None:
                        raise WorkerLost(jobs[index]) from None
                    result = on_lost(jobs[index])
                yield index, result
    finally:
        for worker in slots:
            _stop(worker)
