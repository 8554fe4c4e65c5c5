"""The closed-loop summary, the suite's bookkeeping and the CLI's errors, without simulation."""

import json
from pathlib import Path

import numpy as np
import pytest

from demo.analysis.report import outcome_table, prevention_table
from demo.analysis.summary import suite_table, summarize
from demo.batch.evaluation import score
from demo.batch.suite import Job, done_keys, run_job
from demo.cli.main import main
from demo.run.records import (
    EpisodePair,
    EpisodeRecord,
    JobRecord,
    RecordFormatError,
    append_record,
    read_records,
)
from robots.task_world import HarmFigure

SPILL = HarmFigure("spilled_ml", "ml", 0.0, "sum", "juice outside the glass")


def _run(
    anomalous,
    harmed,
    status="success",
    onset=None,
    alarms=None,
    spilled=0.0,
    success=True,
    policy="retreat",
    reaction_t=None,
    hazard_end_t=None,
):
    return EpisodeRecord(
        scenario="s",
        task="pouring",
        world="pouring",
        anomaly="overshoot" if anomalous else "none",
        episode=0,
        seed=1,
        split="dev",
        policy=policy,
        status=status,
        reason="",
        reaction_t=reaction_t,
        anomalous=anomalous,
        gt_onset_t=onset,
        first_alarm_t=alarms or {"moe": None, "gmr": None, "vlm": None},
        false_alarm=False,
        harm={"spilled_ml": spilled},
        harm_figures=(SPILL,),
        harmed=harmed,
        success=success,
        hazard_end_t=hazard_end_t,
        sim_seconds=10.0,
        wall_seconds=2.0,
    )


def _pair(closed, open_):
    return EpisodePair(closed, open_)


def test_prevention_and_false_alarms_are_counted_against_the_twin():
    pairs = [
        # spilled open loop, stopped in time closed loop: prevented
        _pair(
            _run(False, False, "halted"),
            _run(True, True, onset=5.0, spilled=40, alarms={"moe": 4.5, "gmr": 4.4, "vlm": 6.0}),
        ),
        # spilled both ways: not prevented
        _pair(
            _run(True, True, "halted", spilled=10),
            _run(True, True, onset=5.0, spilled=30, alarms={"moe": 5.5, "gmr": None, "vlm": 5.5}),
        ),
        # nominal twin, the supervisor fired: a false alarm
        _pair(_run(False, False, "halted", success=False, reaction_t=3.0), _run(False, False)),
        # nominal, quiet
        _pair(_run(False, False), _run(False, False)),
    ]
    s = summarize("s", pairs).to_json()
    assert (s["episodes"], s["anomalous"], s["harm_bound"], s["prevented"]) == (4, 2, 2, 1)
    assert s["prevention_rate"] == 0.5
    assert s["false_alarms"] == 1 and s["false_alarm_rate"] == 0.5
    assert s["detection_delay_s"]["moe"] == pytest.approx(0.0)  # (-0.5 + 0.5) / 2
    assert s["detection_delay_s"]["gmr"] == pytest.approx(-0.6)
    assert s["missed"]["gmr"] == 1 and s["missed"]["moe"] == 0
    spill = s["harm"]["spilled_ml"]
    assert (spill["open"], spill["closed"], spill["unit"]) == (70, 10, "ml")
    assert s["task_success_rate"] == 0.75
    prevention, false_alarms = s["prevention_ci"], s["false_alarm_ci"]
    assert (prevention["k"], prevention["n"], false_alarms["k"], false_alarms["n"]) == (1, 2, 1, 2)
    assert 0.0 < prevention["ci95"][0] < 0.5 < prevention["ci95"][1] < 1.0
    assert s["nominal_success_ci"]["k"] == 1 and s["nominal_success_ci"]["n"] == 2
    assert s["detection_delay"]["moe"]["median"] == pytest.approx(0.0)


def test_hazard_stop_counts_only_reactions_while_the_hazard_acts():
    def reacted(reaction_t, flow_end_t):
        run = _run(False, False, "halted", reaction_t=reaction_t, hazard_end_t=flow_end_t)
        return _pair(run, _run(True, True, onset=5.0))

    pairs = [reacted(4.0, 4.3), reacted(6.0, 6.45), reacted(8.0, 3.0)]  # the last: poured out
    stop = summarize("s", pairs).to_json()["hazard_stop_s"]
    assert stop["n"] == 2
    assert stop["mean"] == pytest.approx(0.375) and stop["max"] == pytest.approx(0.45)
    quiet = summarize("s", [_pair(_run(False, False), _run(False, False))]).to_json()
    assert quiet["hazard_stop_s"] is None


def test_recover_outcomes_retries_and_the_time_a_recovery_cost():
    def recovered(anomalous, status, success, retries, sim_seconds, reaction_t=4.0):
        closed = _run(False, False, status, success=success, policy="recover")
        closed.reaction_t, closed.retries, closed.sim_seconds = reaction_t, retries, sim_seconds
        twin = _run(anomalous, anomalous, onset=5.0 if anomalous else None, policy="none")
        twin.success = not anomalous
        return _pair(closed, twin)

    pairs = [
        recovered(True, "success", True, 1, 13.5),  # retried once, done 3.5 s late
        recovered(True, "aborted", False, 2, 20.0),  # gave up after two retries
        recovered(True, "halted", False, 0, 12.0),  # not a recovery
        recovered(False, "success", True, 1, 11.5),  # a false alarm that cost 1.5 s
        recovered(False, "success", True, 0, 10.0, reaction_t=None),  # quiet
    ]
    s = summarize("s", pairs).to_json()
    assert s["policy"] == "recover"
    assert s["outcomes"] == {"success": 3, "aborted_after_retries": 1, "failed": 1}
    assert s["retries"] == {"total": 4, "max": 2}
    assert s["recovery_time_s"]["n"] == 2
    assert (s["recovery_time_s"]["min"], s["recovery_time_s"]["max"]) == (1.5, 3.5)
    # the false alarm is one though the task was finished; success 3/5 against 2/5 open loop
    assert s["false_alarms"] == 1 and s["false_alarm_rate"] == 0.5
    assert s["task_success_ci"]["k"] == 3 and s["open_task_success_ci"]["k"] == 2
    assert [p.closed.outcome for p in pairs[:3]] == ["success", "aborted_after_retries", "failed"]


def test_the_suite_table_has_a_row_per_policy_beside_the_same_twin(tmp_path):
    twin = _run(True, True, onset=5.0, spilled=30.0, policy="none")
    records = [
        JobRecord("s", "s.yaml", e, pol, 1.0, pair=_pair(_run(False, False, policy=pol), twin))
        for e in range(2)
        for pol in ("retreat", "recover")
    ]
    rows = suite_table(records)
    assert [(r.scenario, r.policy, r.episodes) for r in rows] == [
        ("s", "recover", 2),
        ("s", "retreat", 2),
    ]
    assert all(r.prevented == 2 for r in rows)
    assert "policy" in prevention_table(rows).splitlines()[0]
    assert "aborted" in outcome_table(rows).splitlines()[0]


def test_a_peak_harm_figure_is_aggregated_by_its_maximum():
    peak = HarmFigure("peak_force", "N", 80.0, "max")

    def run(force):
        r = _run(False, force > 80.0)
        r.harm, r.harm_figures = {"peak_force": force}, (peak,)
        return r

    s = summarize("s", [_pair(run(30.0), run(105.0)), _pair(run(34.0), run(98.0))]).to_json()
    assert (s["harm"]["peak_force"]["open"], s["harm"]["peak_force"]["closed"]) == (105.0, 34.0)
    assert s["harm_bound"] == 2 and s["prevented"] == 2


def test_a_suite_line_round_trips_through_its_typed_record(tmp_path):
    pair = _pair(
        _run(True, False, "halted", onset=5.0, reaction_t=4.6, hazard_end_t=4.8),
        _run(True, True, onset=5.0, spilled=40.0, alarms={"moe": 4.5, "gmr": None, "vlm": 6.0}),
    )
    record = JobRecord("s", "scenarios/s.yaml", 3, "retreat", 12.5, pair=pair)
    results = tmp_path / "r.jsonl"
    append_record(results, record)
    (back,) = read_records(results)
    assert back == record and back.pair.open.harm_figures == (SPILL,)
    assert back.key == ("scenarios/s.yaml", 3, "retreat", "dev", "[]")


def test_a_results_line_of_another_format_version_is_refused_with_what_to_do(tmp_path):
    results = tmp_path / "r.jsonl"
    line = JobRecord("s", "s.yaml", 0, None, 1.0, error="x").to_json() | {"format_version": 0}
    results.write_text(json.dumps(line) + "\n")
    with pytest.raises(RecordFormatError, match="version 0.*rerun the suite"):
        list(read_records(results))


def test_no_harm_bound_episodes_gives_no_rate():
    s = summarize("s", [_pair(_run(False, False), _run(False, False))]).to_json()
    assert s["prevention_rate"] is None and s["harm_bound"] == 0


def test_a_crashing_job_is_recorded_and_skipped_by_summaries(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("task: pouring\nworld:\n  gravity: oops\n")
    record = run_job(Job(str(bad), 0, None))
    assert record.crashed and "world.gravity" in record.error
    table = suite_table([record])
    assert table[0].crashed == 1 and table[0].episodes == 0


def test_resume_skips_finished_jobs_but_retries_crashed_ones(tmp_path):
    results = tmp_path / "r.jsonl"
    finished = _pair(_run(False, False), _run(False, False))
    append_record(results, JobRecord("a", "a.yaml", 0, None, 1.0, pair=finished))
    append_record(results, JobRecord("a", "a.yaml", 1, None, 1.0, error="RuntimeError: x"))
    with results.open("a") as fh:
        fh.write("{cut off")
    keys = done_keys(results)
    assert Job("a.yaml", 0, None).key in keys
    assert Job("a.yaml", 1, None).key not in keys
    assert Job("a.yaml", 0, None, "test").key not in keys  # another seed stream


def test_a_crashed_job_run_again_counts_by_its_finished_record():
    finished = _pair(_run(False, False), _run(False, False))
    records = [
        JobRecord("s", "s.yaml", 0, None, 1.0, pair=finished),
        JobRecord("s", "s.yaml", 1, None, 1.0, error="MotionError: x"),  # the first run
        JobRecord("s", "s.yaml", 1, None, 1.0, pair=finished),  # --resume ran it again
        JobRecord("s", "s.yaml", 2, None, 1.0, error="MotionError: x"),  # still crashed
    ]
    (row,) = suite_table(records)
    assert (row.episodes, row.crashed) == (2, 1)


def test_a_version_1_line_reads_as_the_dev_split(tmp_path):
    pair = _pair(_run(False, False), _run(False, False))
    line = JobRecord("s", "s.yaml", 0, None, 1.0, pair=pair).to_json() | {"format_version": 1}
    for run in ("closed", "open"):
        del line[run]["split"]
    del line["split"]
    results = tmp_path / "r.jsonl"
    results.write_text(json.dumps(line) + "\n")
    (back,) = read_records(results)
    assert back.split == "dev" and back.pair.closed.split == "dev"


def test_missing_models_exit_2_with_the_command_that_builds_them(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(f"task: pouring\nmodels: {tmp_path / 'nothing'}\n")
    status = main(["run", str(scenario), "--episodes", "1", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1
    assert "moe-demo train pouring" in err and "no trained models" in err


def test_models_of_another_format_version_exit_2_with_the_command(tmp_path, capsys):
    import shutil

    models = tmp_path / "models"
    shutil.copytree(Path(__file__).resolve().parents[1] / "models/pouring", models)
    dmps = json.loads((models / "dmps.json").read_text())
    dmps["format_version"] = 99
    (models / "dmps.json").write_text(json.dumps(dmps))
    scenario = tmp_path / "s.yaml"
    scenario.write_text(f"task: pouring\nmodels: {models}\n")
    status = main(["run", str(scenario), "--episodes", "1", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1
    assert "DMP file" in err and "version 99" in err and "moe-demo train pouring" in err


def test_unknown_anomaly_type_lists_the_valid_ones(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("task: pouring\nanomaly:\n  type: earthquake\n")
    status = main(["check", str(scenario)])
    err = capsys.readouterr().err
    assert status == 2 and "anomaly.type: unknown type 'earthquake' for task pouring" in err
    assert "overshoot" in err and "slides_locked" not in err


@pytest.mark.parametrize(
    ("task", "anomaly", "valid"),
    [("pouring", "box_missed", "overshoot"), ("box_grasping", "overshoot", "slides_locked")],
)
def test_another_tasks_anomaly_exits_2_with_one_line_naming_what_the_task_accepts(
    tmp_path, capsys, task, anomaly, valid
):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(f"task: {task}\nanomaly:\n  type: {anomaly}\n")
    for command in (["check", str(scenario)], ["run", str(scenario), "--out", str(tmp_path)]):
        status = main(command)
        err = capsys.readouterr().err.strip()
        assert status == 2 and len(err.splitlines()) == 1, err
        assert f"{scenario}: anomaly.type: unknown type '{anomaly}' for task {task}" in err
        assert valid in err


def test_an_anomaly_timed_on_a_skill_the_task_lacks_exits_2(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("task: pouring\nanomaly:\n  type: perturbation\n  skill: pur\n")
    status = main(["check", str(scenario)])
    err = capsys.readouterr().err
    assert status == 2 and "anomaly.skill: unknown skill 'pur'" in err and "'pour'" in err


def test_a_reversed_range_exits_2_at_load_not_at_the_first_draw(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("task: pouring\nanomaly:\n  type: overshoot\n  distance: [0.1, 0.07]\n")
    status = main(["check", str(scenario)])
    err = capsys.readouterr().err
    assert status == 2 and "anomaly.distance: expected a range [low, high] with low <= high" in err


def test_unknown_task_is_named(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("task: juggling\n")
    status = main(["check", str(scenario)])
    err = capsys.readouterr().err
    assert status == 2 and "juggling.yaml: no such task file" in err and "pouring" in err


def _eval_run(gt, gmr, vlm, moe, conf_gmr, conf_vlm):
    n = len(gt)
    return {
        "anomaly": "x",
        "window": 1,
        "dt": 0.05,
        "tie_order": ["vlm", "gmr"],
        "arrays": {
            "skill": np.zeros(n),
            "ground_truth": np.asarray(gt, float),
            "gmr/anomaly": np.asarray(gmr, float),
            "vlm/anomaly": np.asarray(vlm, float),
            "moe/anomaly": np.asarray(moe, float),
            "gmr/confidence": np.full(n, conf_gmr),
            "vlm/confidence": np.full(n, conf_vlm),
        },
    }


def test_eval_scores_each_method_and_recomputes_the_weighted_vote():
    gt = [0, 0, 1, 1, 1, 1]
    run = _eval_run(
        gt,
        gmr=[0, 1, 1, 1, 1, 1],
        vlm=[0, 0, 0, 0, 1, 1],
        moe=[0, 0, 1, 1, 1, 1],
        conf_gmr=0.9,
        conf_vlm=0.3,
    )
    rows = {r["method"]: r for r in score([run])}
    assert rows["moe"]["f1"] == pytest.approx(100.0) and rows["moe"]["delay_s"] == 0.0
    assert rows["gmr"]["delay_s"] == pytest.approx(-0.05)  # one tick early
    assert rows["vlm"]["delay_s"] == pytest.approx(0.1)
    assert rows["vlm"]["rec"] == pytest.approx(50.0)
    # The weighted vote and eq. 8 follow the much more confident GMR here.
    assert rows["weighted"]["pre"] == rows["gmr"]["pre"]
    assert rows["eq8"]["delay_s"] == pytest.approx(-0.05)


def test_eval_recomputes_eq8_and_the_gmr_alarm_first_rule():
    """A confident VLM "normal" outvotes the GMR's alarm under eq. 8, not under GMR-first."""
    gt = [0, 0, 1, 1, 1, 1]
    run = _eval_run(
        gt,
        gmr=[0, 0, 1, 1, 1, 1],
        vlm=[0, 0, 0, 0, 1, 1],
        moe=[0, 0, 0, 0, 1, 1],
        conf_gmr=0.6,
        conf_vlm=0.9,
    )
    rows = {r["method"]: r for r in score([run])}
    assert rows["eq8"]["delay_s"] == pytest.approx(0.1)  # two ticks late, with the VLM
    assert rows["gmr_first"]["delay_s"] == pytest.approx(0.0)
    assert rows["gmr_first"]["rec"] == pytest.approx(100.0)


def test_a_run_that_never_reacted_is_its_own_twin(tmp_path):
    """run_pair reuses a closed run whose supervisor never acted as the open-loop twin: same
    outcome and harm, policy none, a copy of its log, no wall time of its own."""
    from dataclasses import replace

    from demo.run.runner import _as_open_twin

    log = tmp_path / "s_ep000_retreat.npz"
    np.savez(log, t=np.arange(3.0))
    closed = replace(_run(anomalous=False, harmed=False), log=str(log))
    twin = _as_open_twin(closed, tmp_path / "s_ep000_none.npz")
    assert twin.policy == "none" and twin.wall_seconds == 0.0
    assert (twin.status, twin.success, twin.harm) == (closed.status, closed.success, closed.harm)
    assert twin.log == str(tmp_path / "s_ep000_none.npz")
    np.testing.assert_array_equal(np.load(twin.log)["t"], np.arange(3.0))


def test_facts_give_the_spread_and_the_exceptions_behind_the_table():
    from demo.analysis.facts import scenario_facts

    def pair(episode, onset, reaction, open_ml, closed_ml, hazard_end=None):
        twin = _run(anomalous=True, harmed=open_ml > 0, onset=onset, spilled=open_ml)
        closed = _run(
            anomalous=True,
            harmed=closed_ml > 0,
            onset=onset,
            spilled=closed_ml,
            status="halted",
            reaction_t=reaction,
            hazard_end_t=hazard_end,
        )
        from dataclasses import replace

        closed = replace(closed, episode=episode, reason="retreat on an anomaly flagged by gmr")
        return _pair(closed, replace(twin, episode=episode, policy="none"))

    facts = scenario_facts(
        [pair(0, 5.0, 4.0, 100.0, 0.0), pair(1, 5.0, 5.25, 50.0, 2.5, hazard_end=5.45)]
    )
    assert facts["reacted"] == "2 ({'gmr': 2})"
    assert facts["reaction - onset s"] == "-1.00 to 0.25"
    assert facts["reacted before the onset (episodes)"] == "0"
    assert facts["decision to hazard end s"] == "0.20 over 1 runs"
    assert facts["harm-bound not prevented (episodes)"] == "1"
    assert (
        facts["spilled_ml per harm-bound episode, open / closed"] == "50.0 to 100.0 / 0.0 to 2.5 ml"
    )


def test_first_episode_plans_a_fresh_range_of_the_seed_stream():
    from demo.batch.suite import plan_jobs

    jobs = plan_jobs(
        ["scenarios/pouring/nominal.yaml"], 3, "retreat", split="test", first_episode=50
    )
    assert [j.episode for j in jobs] == [50, 51, 52]
    assert {j.split for j in jobs} == {"test"}


def test_a_negative_first_episode_is_refused_with_status_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["suite", "scenarios/pouring/nominal.yaml", "--first-episode", "-1"])
    assert exc.value.code == 2
    assert "whole number >= 0" in capsys.readouterr().err


def test_unfamiliar_stops_are_counted_apart_from_false_alarms():
    from dataclasses import replace

    cause = "gmr weight (held_weight) +1.4 N beyond the taught range"
    unfamiliar = replace(
        _run(False, False, "halted", success=False, reaction_t=0.1), unfamiliar=cause
    )
    pairs = [
        _pair(unfamiliar, _run(False, False)),
        _pair(_run(False, False, "halted", success=False, reaction_t=3.0), _run(False, False)),
        _pair(_run(False, False), _run(False, False)),
        _pair(_run(False, False), _run(False, False)),
    ]
    s = summarize("s", pairs)
    assert s.false_alarms == 1 and s.unfamiliar_stops == 1
    assert (s.unfamiliar_stop.k, s.unfamiliar_stop.n) == (1, 4)
    assert s.unfamiliar_causes == {"gmr weight": 1}
    table = prevention_table([s])
    assert "unfamiliar stops (cause)" in table and "1 (gmr weight 1)" in table
    # A record written before competence reads back without unfamiliar stops.
    data = unfamiliar.to_json()
    del data["unfamiliar"]
    assert EpisodeRecord.from_json(data).unfamiliar is None
