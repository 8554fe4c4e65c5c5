"""``moe-demo suite --backend ray`` gives the records the local pool gives, and a sweep runs
through it.

The Ray test starts a local Ray instance (Ray is in the ``dev`` extra, so ``make test`` runs
it; about 35 s here); without Ray, the backend must say how to get it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from demo.batch.suite import Job, done_keys, run_job, run_jobs
from demo.cli.main import main
from demo.errors import UserError
from demo.run.records import JobRecord, read_records

REPO = Path(__file__).resolve().parents[1]


def test_without_ray_the_backend_names_the_extra(monkeypatch):
    from demo.batch.ray_backend import ray_map

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(UserError, match=r"pip install '\.\[ray\]'"):
        next(ray_map(run_job, [Job("x.yaml", 0, None)], workers=1))


def _outcome(record: JobRecord) -> tuple:
    """What must not depend on the backend: the episode and both runs' physical results."""
    if record.crashed:
        return (record.scenario, record.episode, "crashed", record.error)
    closed, open_ = record.pair.closed, record.pair.open
    return (
        record.scenario,
        record.episode,
        closed.status,
        round(closed.sim_seconds, 6),
        tuple(sorted(closed.harm.items())),
        tuple(sorted(open_.harm.items())),
    )


def test_ray_tasks_give_the_local_pool_records_and_resume_the_same(tmp_path):
    ray = pytest.importorskip("ray")
    scenario = tmp_path / "box_gmr_only.yaml"  # short and camera-free: GMR only
    scenario.write_text(
        f"extends: {REPO / 'scenarios/box_grasping/nominal.yaml'}\n"
        "name: box_gmr_only\nmonitor:\n  experts: [gmr]\n"
    )
    broken = tmp_path / "broken.yaml"
    broken.write_text("task: box_grasping\nworld:\n  gravity: oops\n")
    jobs = [Job(str(scenario), e, None) for e in (0, 1)] + [Job(str(broken), 0, None)]

    local = list(run_jobs(jobs, tmp_path / "local.jsonl", workers=1, progress=False))
    sweep = tmp_path / "sweep.jsonl"
    try:
        remote = list(run_jobs(jobs, tmp_path / "ray.jsonl", workers=2, backend="ray"))
        # A sweep through the same backend: one job per grid point, each with its point.
        argv = ["sweep", str(scenario), "--set", "monitor.window=4,8", "--episodes", "1"]
        argv += ["--backend", "ray", "--results", str(sweep), "--out", str(tmp_path), "--quiet"]
        assert main(argv) == 0
    finally:
        ray.shutdown()
    windows = sorted(r.overrides["monitor.window"] for r in read_records(sweep))
    assert windows == [4, 8] and not any(r.crashed for r in read_records(sweep))

    assert sorted(map(_outcome, remote)) == sorted(map(_outcome, local))
    assert len(list(read_records(tmp_path / "ray.jsonl"))) == 3  # every record written as it came
    # Resume: the finished pairs count as done, the crashed job is retried.
    assert done_keys(tmp_path / "ray.jsonl") == done_keys(tmp_path / "local.jsonl")
    assert len(done_keys(tmp_path / "ray.jsonl")) == 2
