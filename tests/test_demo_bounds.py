"""moe-demo bounds: the oracle's prevention against its latency, and the MoE's operating point
(synthetic records: no simulation)."""

from demo.bounds.oracle_bounds import bounds_table, moe_points, oracle_curves, plot_bounds
from demo.cli.main import main
from demo.run.records import EpisodePair, JobRecord, append_record
from tests.test_demo_runner import _run


def _twin(onset=5.0, moe_alarm=5.2):
    return _run(True, True, onset=onset, spilled=30.0, policy="none",
                alarms={"moe": moe_alarm, "gmr": None, "vlm": moe_alarm})  # fmt: skip


def _sweep_records():
    # The oracle prevents every spill at 0 s, half of them at 0.25 s, none at 1 s.
    records = []
    for latency, prevented in ((0.0, 4), (0.25, 2), (1.0, 0)):
        for e in range(4):
            closed = _run(True, e >= prevented, policy="retreat")
            records.append(
                JobRecord(
                    "blows",
                    "b.yaml",
                    e,
                    None,
                    1.0,
                    pair=EpisodePair(closed, _twin()),
                    overrides={"monitor.oracle.latency": latency},
                )  # fmt: skip
            )
    return records


def _suite_records():
    # The MoE decides 0.2 s after the onset and prevents 3 of 4; the oracle at 0 s all 4.
    records = []
    for e in range(4):
        pair = EpisodePair(_run(True, e == 3), _twin(moe_alarm=5.2), _run(True, False))
        records.append(JobRecord("blows", "b.yaml", e, None, 1.0, pair=pair))
    return records


def test_the_oracle_curve_and_the_moe_point_and_its_ratio(tmp_path):
    curves = oracle_curves(_sweep_records())
    assert [(lat, ci["k"], ci["n"]) for lat, ci in curves["blows"]] == [
        (0.0, 4, 4),
        (0.25, 2, 4),
        (1.0, 0, 4),
    ]
    point = moe_points(_suite_records())["blows"]
    assert abs(point["latency_s"] - 0.2) < 1e-9
    assert point["prevention_ci"]["k"] == 3 and point["oracle_prevention_ci"]["k"] == 4
    assert point["moe_vs_oracle"] == 0.75
    text = bounds_table(curves, {"blows": point})
    assert "oracle 0.25 s" in text.splitlines()[0] and "0.75" in text.splitlines()[2]
    png = plot_bounds(curves, {"blows": point}, tmp_path / "b.png")
    assert png.stat().st_size > 10_000


def test_the_command_reads_both_files_and_names_a_missing_one(tmp_path, capsys):
    sweep, suite = tmp_path / "sweep.jsonl", tmp_path / "suite.jsonl"
    for rec in _sweep_records():
        append_record(sweep, rec)
    for rec in _suite_records():
        append_record(suite, rec)
    out = tmp_path / "bounds.png"
    assert main(["bounds", "--sweep", str(sweep), "--suite", str(suite), "--out", str(out)]) == 0
    assert "MoE / oracle" in capsys.readouterr().out and out.exists()
    assert main(["bounds", "--sweep", str(tmp_path / "no.jsonl"), "--suite", str(suite)]) == 2
    assert "no such results file" in capsys.readouterr().err
