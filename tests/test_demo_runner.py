"""The closed-loop summary, the suite's bookkeeping and the CLI's errors, without simulation."""

import json
from pathlib import Path

import numpy as np
import pytest

from demo.cli import main
from demo.evaluation import score
from demo.runner import summarize
from demo.suite import Job, done_keys, run_job, suite_table


def _run(anomalous, harmed, status="success", onset=None, alarms=None, spilled=0.0, success=True):
    return {
        "anomalous": anomalous,
        "harmed": harmed,
        "status": status,
        "gt_onset_t": onset,
        "first_alarm_t": alarms or {"moe": None, "gmr": None, "vlm": None},
        "false_alarm": False,
        "harm": {"spilled_ml": spilled},
        "success": success,
        "sim_seconds": 10.0,
        "wall_seconds": 2.0,
    }


def _pair(closed, open_, policy="retreat"):
    return {
        "scenario": "s",
        "episode": 0,
        "seed": 1,
        "policy": policy,
        "status": closed["status"],
        "closed": closed,
        "open": open_,
    }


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
        _pair(_run(False, False, "halted", success=False), _run(False, False)),
        # nominal, quiet
        _pair(_run(False, False), _run(False, False)),
    ]
    s = summarize("s", pairs)
    assert (s["episodes"], s["anomalous"], s["harm_bound"], s["prevented"]) == (4, 2, 2, 1)
    assert s["prevention_rate"] == 0.5
    assert s["false_alarms"] == 1 and s["false_alarm_rate"] == 0.5
    assert s["detection_delay_s"]["moe"] == pytest.approx(0.0)  # (-0.5 + 0.5) / 2
    assert s["detection_delay_s"]["gmr"] == pytest.approx(-0.6)
    assert s["missed"]["gmr"] == 1 and s["missed"]["moe"] == 0
    assert s["spilled_open"] == 70 and s["spilled_closed"] == 10
    assert s["task_success_rate"] == 0.75


def test_flow_stop_counts_only_reactions_during_a_pour():
    def reacted(reaction_t, flow_end_t):
        run = _run(False, False, "halted")
        run["reaction_t"], run["harm"]["flow_end_t"] = reaction_t, flow_end_t
        return _pair(run, _run(True, True, onset=5.0))

    pairs = [reacted(4.0, 4.3), reacted(6.0, 6.45), reacted(8.0, 3.0)]  # the last: poured out
    stop = summarize("s", pairs)["flow_stop_s"]
    assert stop["n"] == 2
    assert stop["mean"] == pytest.approx(0.375) and stop["max"] == pytest.approx(0.45)
    assert summarize("s", [_pair(_run(False, False), _run(False, False))])["flow_stop_s"] is None


def test_no_harm_bound_episodes_gives_no_rate():
    s = summarize("s", [_pair(_run(False, False), _run(False, False))])
    assert s["prevention_rate"] is None and s["harm_bound"] == 0


def test_a_crashing_job_is_recorded_and_skipped_by_summaries(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("task: pouring\nworld:\n  gravity: oops\n")
    record = run_job(Job(str(bad), 0, None, None))
    assert record["status"] == "crashed" and "world.gravity" in record["error"]
    table = suite_table([record])
    assert table[0]["crashed"] == 1 and table[0]["episodes"] == 0


def test_resume_skips_finished_jobs_but_retries_crashed_ones(tmp_path):
    results = tmp_path / "r.jsonl"
    lines = [
        {"scenario_path": "a.yaml", "episode": 0, "requested_policy": None, "status": "halted"},
        {"scenario_path": "a.yaml", "episode": 1, "requested_policy": None, "status": "crashed"},
    ]
    results.write_text("\n".join(json.dumps(x) for x in lines) + "\n{cut off")
    keys = done_keys(results)
    assert Job("a.yaml", 0, None, None).key in keys
    assert Job("a.yaml", 1, None, None).key not in keys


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
    assert status == 2 and "anomaly.type: unknown type 'earthquake'" in err
    assert "overshoot" in err and "slides_locked" in err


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
    # The weighted vote follows the much more confident GMR here.
    assert rows["weighted"]["pre"] == rows["gmr"]["pre"]
