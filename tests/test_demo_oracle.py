"""The oracle expert fires exactly its latency after the truth it reads, and the point of no
return is found by bisection on a forced decision time."""

from dataclasses import replace
from pathlib import Path

import pytest

from demo.bounds.decision_fork import ForkedDecisions, forced_decision, full_run_prevented
from demo.bounds.ponr import bisect_point_of_no_return, point_of_no_return
from demo.config.scenario import OracleSettings
from demo.run.oracle import OracleExpert
from demo.run.rollout import load_inputs
from demo.run.runner import run_pair
from detectors import Observation

REPO = Path(__file__).resolve().parents[1]
TICK = 0.02  # s, the pouring monitor's 50 Hz


def _obs(t):
    return Observation(t, "pour", "", 0.5, {})


def test_the_oracle_fires_its_latency_after_the_onset_and_stays_fired():
    state = {"anomalous": False}
    oracle = OracleExpert(lambda: state["anomalous"], latency=0.3)
    fired = []
    for i in range(200):
        t = i * TICK
        state["anomalous"] = 1.0 <= t < 1.1  # a short anomaly: the oracle latches its onset
        if i == 100:
            oracle.reset("another skill")  # the onset belongs to the episode
        out = oracle.step(_obs(t))
        assert out.confidence in (0.0, 1.0)
        fired.append(out.anomaly)
    first = fired.index(True) * TICK
    assert first == pytest.approx(1.3, abs=1e-9) and all(fired[fired.index(True) :])


def test_an_at_time_oracle_fires_at_its_time_whatever_happens():
    oracle = OracleExpert(None, latency=0.5)
    assert [oracle.step(_obs(t)).anomaly for t in (0.0, 0.48, 0.5, 0.52)] == [0, 0, 1, 1]
    with pytest.raises(ValueError, match="latency"):
        OracleExpert(None, latency=-0.1)


def test_bisection_finds_a_known_point_of_no_return_within_a_tick():
    calls = []

    def prevented(t):
        calls.append(t)
        return t <= 2.37  # s: deciding later spills

    found = bisect_point_of_no_return(prevented, 0.0, 10.0, TICK)
    assert 2.37 - TICK <= found <= 2.37 and len(calls) <= 12
    assert bisect_point_of_no_return(lambda t: False, 0.0, 10.0, TICK) is None
    assert bisect_point_of_no_return(lambda t: True, 0.0, 10.0, TICK) == 10.0


def test_the_point_of_no_return_is_swept_from_the_onset_and_holds_for_every_earlier_tick():
    calls = []

    def record(prevented):
        def wrapped(t):
            calls.append(t)
            return prevented(t)

        return wrapped

    # A push at 4 s spills at 6 s; every decision up to 5 s prevents.
    found, search = point_of_no_return(record(lambda t: t <= 5.0), 4.0, 6.0, TICK)
    assert (found, search) == (pytest.approx(5.0), "scan")
    assert calls[0] == 4.0 and calls == sorted(calls)  # forward only: a forked pause follows
    # Not monotone (a retreat that catches the push badly spills, a later one not): the first
    # failure at 4.12 s bounds it, whatever prevents after it.
    found, _ = point_of_no_return(lambda t: t <= 4.1 or 4.2 <= t <= 5.0, 4.0, 6.0, TICK)
    assert found == pytest.approx(4.1)
    # Not even the onset prevents (the harm was set up before its ground truth): a bisection
    # before the onset.
    calls.clear()
    found, search = point_of_no_return(record(lambda t: t <= 2.0), 4.0, 6.0, TICK)
    assert 2.0 - TICK <= found <= 2.0 and search == "bisection" and max(calls) == 4.0
    # Overshoot: the ground truth is the harm itself, so a bisection on [0, harm].
    found, search = point_of_no_return(lambda t: t <= 5.2, 7.0, 7.0, TICK)
    assert 5.2 - TICK <= found <= 5.2 and search == "bisection"


@pytest.mark.needs_models
def test_decisions_forked_from_a_paused_run_answer_as_runs_from_the_start():
    """Locked slides (dev episode 0): locked at 4.00 s, overloaded at 5.95 s open loop."""
    import torch

    torch.set_num_threads(1)  # as the MoE's run sets it: a fork needs one intra-op thread
    inputs = load_inputs(REPO / "scenarios/box_grasping/slides_locked.yaml")
    times = (4.5, 5.93)  # s: 0.5 s after the lock, 20 ms before the overload
    with ForkedDecisions(inputs, 0, "retreat") as decisions:
        answers = [decisions.prevented(t) for t in times]
        assert (decisions.forked, decisions.resimulated) == (2, 0)
    assert answers == [True, False]
    assert [full_run_prevented(inputs, 0, "retreat", t) for t in times] == answers


@pytest.mark.needs_models
def test_a_zero_latency_oracle_stops_the_locked_slides_at_their_onset():
    inputs = load_inputs(REPO / "scenarios/box_grasping/slides_locked.yaml")
    monitor = replace(
        inputs.scenario.monitor,
        experts=("oracle",),
        tie_order=("oracle",),
        window=1,
        oracle=OracleSettings("onset", 0.0),
    )
    oracle_inputs = replace(inputs, scenario=replace(inputs.scenario, monitor=monitor))
    pair, _ = run_pair(oracle_inputs, 0)
    assert pair.open.harmed and not pair.closed.harmed  # > 80 N open loop, not closed loop
    assert pair.closed.first_alarm_t["moe"] == pytest.approx(pair.open.gt_onset_t, abs=1e-9)
    forced = forced_decision(inputs, 1.0).scenario.monitor
    assert forced.experts == ("oracle",) and forced.oracle.kind == "at_time"


def test_the_suite_table_sets_the_moe_against_the_oracle():
    from demo.analysis.report import prevention_table
    from demo.analysis.summary import summarize
    from demo.run.records import EpisodePair, EpisodeRecord

    def run(policy, harmed, anomalous=True):
        return EpisodeRecord(
            "s", "pouring", "pouring", "overshoot", 0, 1, "dev", policy, "halted", "",
            1.0, anomalous, 2.0, {"moe": 1.5}, False, {}, (), harmed, False, None, 10.0, 1.0,
        )  # fmt: skip

    pairs = [
        EpisodePair(run("retreat", False), run("none", True), oracle=run("retreat", False)),
        EpisodePair(run("retreat", True), run("none", True), oracle=run("retreat", False)),
        EpisodePair(run("retreat", True), run("none", True), oracle=run("retreat", True)),
    ]
    summary = summarize("s", pairs)
    s = summary.to_json()
    assert s["oracle_prevention_ci"]["k"] == 2 and s["oracle_prevention_ci"]["n"] == 3
    assert s["moe_vs_oracle"] == pytest.approx(0.5)  # the MoE prevented 1 of the oracle's 2
    assert "MoE / oracle" in prevention_table([summary]).splitlines()[0]
    back = EpisodePair.from_json(pairs[0].to_json())
    assert back.oracle == pairs[0].oracle


def test_the_suite_table_gives_the_point_of_no_return_and_the_moes_margin():
    from demo.analysis.report import prevention_table
    from demo.analysis.summary import summarize
    from demo.run.records import EpisodePair, EpisodeRecord, PointOfNoReturn

    def run(policy, harmed, reaction_t):
        return EpisodeRecord(
            "s", "pouring", "pouring", "perturbation", 0, 1, "dev", policy, "halted", "",
            reaction_t, True, 10.0, {"moe": 10.1}, False, {}, (), harmed, False, None, 20.0,
            1.0, harm_onset_t=10.5 if harmed else None,
        )  # fmt: skip

    # Pushes at 10 s spilling at 10.5 s: no return at 10.3 and 10.2 s; the MoE decided at 10.1
    # and 10.25 s (in time, too late); the third push spills whatever is decided.
    pairs = [
        EpisodePair(run("retreat", False, 10.1), run("none", True, None),
                    ponr=PointOfNoReturn(10.3, 0.2, 16, "scan")),
        EpisodePair(run("retreat", True, 10.25), run("none", True, None),
                    ponr=PointOfNoReturn(10.2, -0.05, 11, "scan")),
        EpisodePair(run("retreat", True, 10.1), run("none", True, None),
                    ponr=PointOfNoReturn(None, None, 2, "scan")),
    ]  # fmt: skip
    summary = summarize("s", pairs)
    s = summary.to_json()
    assert s["no_return_after_onset_s"]["median"] == pytest.approx(0.25)  # of 0.3 and 0.2 s
    assert s["moe_margin_s"]["min"] == pytest.approx(-0.05) and s["unpreventable"] == 1
    assert "MoE margin s [IQR]" in prevention_table([summary]).splitlines()[0]
    back = EpisodePair.from_json(pairs[1].to_json())
    assert back.ponr == pairs[1].ponr and back.open.harm_onset_t == 10.5


def test_the_points_of_no_return_say_what_an_oracle_late_by_each_latency_prevents():
    from demo.bounds.ponr import oracle_latency_prevented, ponr_summary

    def row(episode, onset, harm, no_return, decision):
        margin = None if no_return is None or decision is None else no_return - decision
        return {
            "episode": episode, "gt_onset_t": onset, "harm_onset_t": harm,
            "point_of_no_return_t": no_return, "moe_decision_t": decision, "margin_s": margin,
            "moe_prevented": margin is not None and margin >= 0,
        }  # fmt: skip

    # Four pushes at 10 s: no return 0.05, 0.1 and 0.3 s after it, and one no decision saves;
    # one nominal-looking episode never harmed (not counted).
    rows = [
        row(0, 10.0, 10.4, 10.05, 10.12),
        row(1, 10.0, 10.5, 10.1, 10.08),
        row(2, 10.0, 10.6, 10.3, 10.1),
        row(3, 10.0, 10.2, None, 10.1),
        row(4, 10.0, None, None, None),
    ]
    assert oracle_latency_prevented(rows, 0.0) == (3, 4)
    assert oracle_latency_prevented(rows, 0.1) == (2, 4)
    assert oracle_latency_prevented(rows, 0.5) == (0, 4)
    s = ponr_summary(rows)
    assert s["harm_bound"] == 4 and s["unpreventable"] == 1
    assert s["latency_to_prevent_half_s"] == pytest.approx(0.1)  # 2 of 4 have >= 0.1 s
    assert s["moe_prevented"]["k"] == 2 and s["moe_margin_s"]["min"] == pytest.approx(-0.07)


def test_a_cut_off_ponr_results_line_is_named(tmp_path):
    from demo.bounds.ponr_report import read_rows
    from demo.errors import UserError

    results = tmp_path / "ponr.jsonl"
    results.write_text('{"scenario": "s", "split": "dev", "episode": 0}\n{"scenario": "s", "spl')
    with pytest.raises(UserError, match="line 2 is not JSON"):
        read_rows(results)


def test_ponr_checks_every_scenario_file_before_it_runs_any(tmp_path, capsys):
    from demo.cli.main import main

    bad = tmp_path / "bad.yaml"
    nominal = REPO / "scenarios/pouring/nominal.yaml"
    bad.write_text(f"extends: {nominal}\nanomaly: {{type: perturbation, forse: 50}}\n")
    results = tmp_path / "ponr.jsonl"
    good = str(REPO / "scenarios/box_grasping/slides_locked.yaml")
    assert main(["ponr", good, str(bad), "--results", str(results), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.yaml" in err and "forse" in err
    assert not results.exists()  # the good file's episodes did not run first
