"""moe-demo sweep: a grid over scenario fields, validated like files, resumable like a suite."""

from pathlib import Path

import pytest

from demo.batch.suite import done_keys
from demo.batch.sweep import grid, parse_set, plan_sweep, split_values
from demo.cli.main import main
from demo.errors import UserError
from demo.run.records import EpisodePair, EpisodeRecord, JobRecord, append_record

REPO = Path(__file__).resolve().parents[1]
NOMINAL = str(REPO / "scenarios/pouring/nominal.yaml")


def test_values_are_yaml_and_commas_inside_brackets_belong_to_a_value():
    assert split_values("1, 2,[3,4]") == ["1", "2", "[3,4]"]
    assert parse_set("anomaly.force=[40,60],[60,80]") == ("anomaly.force", [[40, 60], [60, 80]])
    assert grid(["monitor.window=4,8", "supervisor.type=halt,retreat"]) == [
        (("monitor.window", 4), ("supervisor.type", "halt")),
        (("monitor.window", 4), ("supervisor.type", "retreat")),
        (("monitor.window", 8), ("supervisor.type", "halt")),
        (("monitor.window", 8), ("supervisor.type", "retreat")),
    ]
    with pytest.raises(UserError, match="KEY=V1,V2"):
        parse_set("monitor.window")


def test_a_bad_key_or_value_exits_2_with_one_line_naming_it(tmp_path, capsys):
    for bad, named in (("monitor.windoww=4", "monitor.windoww"), ("monitor.window=0", ">= 1")):
        results = tmp_path / f"{bad}.jsonl"
        assert main(["sweep", NOMINAL, "--set", bad, "--results", str(results)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and named in err and "nominal.yaml" in err
        assert not results.exists()  # nothing ran


def _finished(job) -> JobRecord:
    """The record of a finished nominal episode of ``job`` (as an interrupted sweep left it)."""
    run = EpisodeRecord(
        "pouring_nominal", "pouring", "pouring", "none", job.episode, 100, "dev", "retreat",
        "success", "", None, False, None, {}, False, {}, (), False, True, None, 27.0, 20.0,
    )  # fmt: skip
    pair = EpisodePair(run, run)
    return JobRecord("pouring_nominal", job.scenario_path, job.episode, None, 20.0, pair=pair,
                     split=job.split, overrides=dict(job.overrides))  # fmt: skip


def test_a_grid_point_applies_to_the_scenario_and_resume_skips_finished_points(tmp_path):
    jobs = plan_sweep([NOMINAL], grid(["monitor.window=1,16"]), 2, None, str(tmp_path))
    assert [dict(j.overrides)["monitor.window"] for j in jobs] == [1, 1, 16, 16]
    assert jobs[0].options.log_dir != jobs[2].options.log_dir  # each grid point logs apart
    results = tmp_path / "r.jsonl"
    append_record(results, _finished(jobs[2]))  # window 16, episode 0 finished
    todo = [j for j in jobs if j.key not in done_keys(results)]
    assert todo == [jobs[0], jobs[1], jobs[3]]
    later = plan_sweep([NOMINAL], grid(["monitor.window=1"]), 2, None, None, first_episode=100)
    assert [j.episode for j in later] == [100, 101]  # fresh seeds past those looked at


def test_grid_points_are_ordered_by_value_not_by_text():
    from demo.run.records import grid_point_order

    points = [{"monitor.window": w} for w in (16, 2, 8, 1, 4)]
    ordered = sorted(points, key=grid_point_order)
    assert [p["monitor.window"] for p in ordered] == [1, 2, 4, 8, 16]  # as text: 1, 16, 2, ...
    mixed = sorted([{"k": "b"}, {"k": 0.5}, {"k": "a"}], key=grid_point_order)
    assert [p["k"] for p in mixed] == [0.5, "a", "b"]
