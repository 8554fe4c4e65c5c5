"""``moe-demo suite``: many scenarios and episodes in parallel, one JSON line per finished pair.

Each job is one episode of one scenario (closed loop + open-loop twin), run in a worker process.
The parent appends every finished job to the results file at once and flushes it, so an
interrupted suite loses nothing; ``--resume`` skips the (scenario, episode, seed, policy) keys
already in the file. A job that raises is recorded with ``status: crashed`` and the error, and
the suite goes on; a diverged simulation is recorded as ``diverged`` by the executor.
"""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from demo.parallel import parallel_map, single_threaded
from demo.runner import load_run_inputs, run_pair, summarize
from demo.scenario import load_scenario


@dataclass(frozen=True)
class Job:
    scenario_path: str
    episode: int
    policy: str | None
    log_dir: str | None

    @property
    def key(self) -> tuple:
        """What identifies a finished job in the results file (for ``--resume``)."""
        return (self.scenario_path, self.episode, self.policy)


_CACHE: dict = {}


def _load(path: str):
    """Scenario, task and models, cached per worker process (models load once)."""
    if path not in _CACHE:
        _CACHE[path] = load_run_inputs(path)
    return _CACHE[path]


def run_job(job: Job) -> dict:
    """Run one pair; never raises (a crash becomes a record)."""
    t0 = time.perf_counter()
    try:
        scenario, task, models = _load(job.scenario_path)
        log_dir = Path(job.log_dir) if job.log_dir else None
        pair, _ = run_pair(scenario, task, models, job.episode, job.policy, log_dir)
        record = pair.to_json()
    except Exception as err:  # noqa: BLE001 - the suite records any failure and goes on
        record = {
            "scenario": Path(job.scenario_path).stem,
            "episode": job.episode,
            "status": "crashed",
            "error": f"{type(err).__name__}: {err}",
            "traceback": traceback.format_exc(limit=5),
        }
    record["scenario_path"] = job.scenario_path
    record["requested_policy"] = job.policy
    record["job_wall_seconds"] = time.perf_counter() - t0
    return record


def run_job_single_threaded(job: Job) -> dict:
    """:func:`run_job` with torch on one thread (for executors that are not our pool)."""
    single_threaded()
    return run_job(job)


def done_keys(results: Path) -> set[tuple]:
    """Keys of the jobs already recorded (crashed ones are retried on resume)."""
    keys = set()
    if results.exists():
        for line in results.read_text().splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue  # a line cut by an interruption
            if rec.get("status") != "crashed":
                keys.add((rec["scenario_path"], rec["episode"], rec.get("requested_policy")))
    return keys


def read_results(results: Path) -> list[dict]:
    out = []
    for line in results.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue
    return out


def plan_jobs(
    paths: Sequence[str], episodes: int | None, policy: str | None, log_dir: str | None
) -> list[Job]:
    jobs = []
    for path in paths:
        scenario = load_scenario(path)  # validates every file before anything runs
        n = episodes or scenario.episodes
        jobs += [Job(str(path), e, policy, log_dir) for e in range(n)]
    return jobs


def run_jobs(
    jobs: Sequence[Job], results: Path, workers: int, progress: bool = True, backend: str = "local"
) -> Iterator[dict]:
    """Run jobs, append each finished record to ``results``, yield it."""
    results.parent.mkdir(parents=True, exist_ok=True)
    if backend == "local":
        records = parallel_map(run_job, jobs, workers, "suite", progress, ordered=False)
    else:
        records = _backend(backend)(jobs, workers)
    with results.open("a") as fh:
        for record in records:
            fh.write(json.dumps(record, default=str) + "\n")
            fh.flush()
            yield record


def _backend(name: str) -> Callable:
    if name == "ray":
        from demo.ray_backend import ray_map

        return ray_map
    raise ValueError(f"unknown backend {name!r}; valid: local, ray")


def suite_table(records: list[dict]) -> list[dict]:
    """One summary per scenario (the suite's table)."""
    by_scenario: dict[str, list[dict]] = {}
    for rec in records:
        by_scenario.setdefault(rec["scenario"], []).append(rec)
    return [
        summarize(name, recs) | {"crashed": sum(r.get("status") == "crashed" for r in recs)}
        for name, recs in sorted(by_scenario.items())
    ]
