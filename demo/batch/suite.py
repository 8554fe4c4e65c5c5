"""``moe-demo suite``: many scenarios and episodes in parallel, one JSON line per finished pair.

Each job is one episode of one scenario (closed loop + open-loop twin), run in a worker process.
The parent appends every finished job to the results file at once and flushes it, so an
interrupted suite loses nothing; ``--resume`` skips the (scenario file, episode, policy) keys
already in the file. A job that raises is recorded with ``status: crashed`` and the error, and
the suite goes on; a diverged simulation is recorded as ``diverged`` by the executor. A job
whose worker process died twice (killed by the out-of-memory killer, say: see
:mod:`demo.parallel`) is recorded as crashed too, with a ``WorkerLost`` error, so a suite
accounts for every job and ``--resume`` reruns it.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from demo.batch.ray_backend import ray_map
from demo.bounds.ponr import pair_point_of_no_return
from demo.config.scenario import Overrides, load_scenario
from demo.config.seeds import Split
from demo.parallel import parallel_map, single_threaded
from demo.run.options import RunOptions
from demo.run.records import (
    JobRecord,
    append_record,
    overrides_key,
    read_records,
)
from demo.run.rollout import RunInputs, load_inputs
from demo.run.runner import run_pair


@dataclass(frozen=True)
class Job:
    """One episode of one scenario file under one policy, with the run's options."""

    scenario_path: str
    episode: int
    policy: str | None
    split: Split = "dev"
    overrides: Overrides = ()  # a sweep's grid point: (dotted key, value) pairs
    options: RunOptions = RunOptions()

    @property
    def key(self) -> tuple:
        """What identifies a finished job in the results file (for ``--resume``)."""
        return (
            self.scenario_path,
            self.episode,
            self.policy,
            self.split,
            overrides_key(dict(self.overrides)),
        )


_CACHE: dict[tuple, RunInputs] = {}


def _load(path: str, split: Split, overrides: Overrides) -> RunInputs:
    """Scenario, task and models, cached per worker process (models load once)."""
    key = (path, split, overrides_key(dict(overrides)))
    if key not in _CACHE:
        _CACHE[key] = load_inputs(path, split=split, overrides=overrides)
    return _CACHE[key]


def run_job(job: Job) -> JobRecord:
    """Run one pair; never raises (a crash becomes a record)."""
    t0 = time.perf_counter()
    name = Path(job.scenario_path).stem  # the scenario's own name once its file has loaded
    try:
        inputs = _load(job.scenario_path, job.split, job.overrides)
        name = inputs.scenario.name
        pair, _ = run_pair(inputs, job.episode, job.policy, job.options)
        policy = job.policy or inputs.scenario.supervisor.type
        if job.options.ponr and policy != "none" and pair.open.harmed:
            pair.ponr = pair_point_of_no_return(inputs, job.episode, policy, pair)
        return JobRecord(
            inputs.scenario.name,
            job.scenario_path,
            job.episode,
            job.policy,
            time.perf_counter() - t0,
            pair=pair,
            split=job.split,
            overrides=dict(job.overrides),
        )
    except Exception as err:  # noqa: BLE001 - the suite records any failure and goes on
        return JobRecord(
            name,
            job.scenario_path,
            job.episode,
            job.policy,
            time.perf_counter() - t0,
            error=f"{type(err).__name__}: {err}",
            traceback=traceback.format_exc(limit=-12),  # the innermost frames, where it failed
            split=job.split,
            overrides=dict(job.overrides),
        )


WORKER_LOST = (
    "WorkerLost: the worker process running this episode died twice (killed by a signal, "
    "e.g. out of memory); rerun with --resume"
)


def lost_job_record(job: Job) -> JobRecord:
    """The crashed record of a job given up because its worker process died twice (no Python
    traceback: the process was killed, it raised nothing)."""
    try:
        name = load_scenario(job.scenario_path, job.overrides).name
    except Exception:  # noqa: BLE001 - the record is made anyway, named by its file
        name = Path(job.scenario_path).stem
    return JobRecord(
        name,
        job.scenario_path,
        job.episode,
        job.policy,
        0.0,  # the time it ran died with its worker
        error=WORKER_LOST,
        traceback=None,
        split=job.split,
        overrides=dict(job.overrides),
    )


def run_job_single_threaded(job: Job) -> JobRecord:
    """:func:`run_job` with torch on one thread (for executors that are not our pool)."""
    single_threaded()
    return run_job(job)


def done_keys(results: Path) -> set[tuple]:
    """Keys of the jobs already recorded (crashed ones are retried on resume)."""
    if not results.exists():
        return set()
    return {r.key for r in read_records(results) if not r.crashed}


def plan_jobs(
    paths: Sequence[str],
    episodes: int | None,
    policy: str | Sequence[str] | None,
    options: RunOptions = RunOptions(),
    *,
    split: Split | None = None,
    overrides: Overrides = (),
    first_episode: int = 0,
) -> list[Job]:
    """Every (scenario, episode, policy) job, in the order of ``paths``, on ``split`` (default:
    each scenario file's own, dev unless it says otherwise), with a sweep's grid point
    ``overrides`` applied (each file is validated with it before anything runs).

    Episodes ``first_episode`` to ``first_episode + n - 1`` of the split's seed stream: a
    range nobody has looked at gives figures on fresh seeds after the first ones were used.

    ``policy``: one supervisor policy, several (each episode runs under each, beside the same
    open-loop twin: e.g. retreat and recover side by side), or None for each scenario's own.

    ``options.ponr``: also find each harm-bound pair's point of no return
    (:mod:`demo.bounds.ponr`; a partial run, forked from a paused one, per monitor tick from the
    onset to it: tens to hundreds).
    """
    policies = [policy] if policy is None or isinstance(policy, str) else list(policy)
    jobs = []
    for path in paths:
        scenario = load_scenario(path, overrides)  # ConfigError names the file and the key
        n = episodes or scenario.episodes
        split_ = split or scenario.split
        point = tuple(overrides)
        jobs += [
            Job(str(path), e, pol, split_, point, options)
            for e in range(first_episode, first_episode + n)
            for pol in policies
        ]
    return jobs


def run_jobs(
    jobs: Sequence[Job], results: Path, workers: int, progress: bool = True, backend: str = "local"
) -> Iterator[JobRecord]:
    """Run jobs, append each finished record to ``results`` at once, yield it; a job whose
    worker died twice (the local backend) is recorded by :func:`lost_job_record`."""
    results.parent.mkdir(parents=True, exist_ok=True)
    if backend == "local":
        records = parallel_map(
            run_job, jobs, workers, "suite", progress, ordered=False, on_lost=lost_job_record
        )
    elif backend == "ray":
        records = ray_map(run_job_single_threaded, jobs, workers)
    else:
        raise ValueError(f"unknown backend {backend!r}; valid: local, ray")
    for record in records:
        append_record(results, record)
        yield record
