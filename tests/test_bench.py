"""A benchmark that measured nothing fails instead of printing NaN, every row of ``moe-demo
bench`` runs and gives finite figures (at tiny sizes), and the in-loop frame benchmark times
the renders and the VLM the loop really runs."""

import json
import math
from pathlib import Path

import pytest

import demo.bench.benchmarks as benchmarks
from demo.bench.benchmarks import BenchmarkError, BenchSizes, check_measured, frame_cost, run_bench
from demo.bench.scaling import BEGIN, END, _fit, scaling_block
from demo.cli.main import main
from demo.run.rollout import load_inputs

REPO = Path(__file__).resolve().parents[1]

# Every row in seconds: two interleaved repeats (a spread to check), half a simulated second
# per timed episode, a few hundred physics steps.
TINY = BenchSizes(repeats=2, control_steps=200, episode_seconds=0.5, arm_frames=2, suite_episodes=2)


def _numbers(value):
    """Every number in a figure set (nested dicts and lists included)."""
    if isinstance(value, dict):
        for item in value.values():
            yield from _numbers(item)
    elif isinstance(value, list):
        for item in value:
            yield from _numbers(item)
    elif isinstance(value, int | float) and not isinstance(value, bool):
        yield value


def test_a_figure_that_measured_nothing_is_an_error():
    assert check_measured({"frames": 3, "render_ms_per_frame": 4.2}) == {
        "frames": 3,
        "render_ms_per_frame": 4.2,
    }
    with pytest.raises(BenchmarkError, match="frames is 0"):
        check_measured({"frames": 0})
    with pytest.raises(BenchmarkError, match="render_ms_per_frame is nan"):
        check_measured({"frames": 2, "render_ms_per_frame": math.nan})
    with pytest.raises(BenchmarkError, match="closed_loop_rtf_spread"):
        check_measured({"closed_loop_rtf_spread": [3.0, math.inf], "repeats": 3})
    with pytest.raises(BenchmarkError, match="parts.vlm.seconds is nan"):
        check_measured({"profiled_functions": 9, "parts": {"vlm": {"seconds": math.nan}}})
    with pytest.raises(BenchmarkError, match="bench frame: no figures"):
        check_measured({}, "frame")


def test_sizes_that_cannot_measure_are_refused():
    with pytest.raises(BenchmarkError, match="at least 2"):
        BenchSizes(suite_episodes=1)
    with pytest.raises(BenchmarkError, match="above 0"):
        BenchSizes(episode_seconds=0.0)


def test_a_row_that_times_nothing_exits_with_status_2(monkeypatch, capsys):
    # As if the timing wrapper no longer saw the loop's renders: 0 frames, no NaN printed.
    monkeypatch.setattr(benchmarks, "frame_cost", lambda inputs, seconds=None: {"frames": 0})
    monkeypatch.setattr(benchmarks, "_arm_render_ab", lambda inputs, frames: {})
    assert main(["bench", "frame", "--json"]) == 2
    captured = capsys.readouterr()
    assert "frames is 0" in captured.err
    assert "nan" not in captured.out


def _check_row(figures: dict) -> None:
    numbers = list(_numbers(figures))
    assert numbers and all(math.isfinite(n) for n in numbers)
    for name, value in figures.items():
        if name.endswith("_spread"):  # [min, max] around the median of the repeats
            low, high = value
            assert low <= figures[name.removesuffix("_spread")] <= high


@pytest.mark.needs_models
@pytest.mark.parametrize("row", ["control", "closed_loop", "frame", "busy", "profile"])
def test_each_row_measures_something_finite_at_tiny_sizes(row):
    figures = run_bench(row, sizes=TINY)
    _check_row(figures)
    if row == "control":
        assert figures["steps"] == 200 and figures["repeats"] == 2
        assert 0.0 < figures["ratio"] < 1.5  # control costs time; never much faster than bare
    elif row == "closed_loop":
        assert figures["monitor_overhead_ratio"] > 1.0  # the monitor and camera cost time
    elif row == "frame":
        # Half a second at 12.5 frames/s, the first frame at t = 0: 7 frames of 80x80
        assert 5 <= figures["frames"] <= 8
        assert figures["frame_height_width"] == [80, 80]
        assert figures["frames_differing_from_whole_scene"] == 0
    elif row == "profile":
        assert figures["sim_seconds"] == pytest.approx(0.5, abs=0.01)
        assert sum(p["share"] for p in figures["parts"].values()) == pytest.approx(1.0)


@pytest.mark.slow
@pytest.mark.needs_models
@pytest.mark.parametrize("row", ["suite", "all"])
def test_the_suite_and_all_rows_measure_something_finite(row):
    figures = run_bench(row, sizes=TINY)
    _check_row(figures)
    assert figures["suite_jobs"] == 2


@pytest.mark.needs_models
def test_the_frame_benchmark_times_every_frame_of_the_loop():
    # Two seconds of pouring at 12.5 frames/s: 25 frames, each rendered and judged by the VLM.
    figures = frame_cost(load_inputs("pouring/nominal.yaml"), seconds=2.0)
    assert 20 <= figures["frames"] <= 26
    check_measured(figures)
    assert 0.1 < figures["render_ms_per_frame"] < 200.0
    assert 0.05 < figures["vlm_ms_per_frame_in_loop"] < 200.0
    assert figures["frames_differing_from_whole_scene"] == 0


def test_an_unknown_benchmark_exits_with_status_2(capsys):
    assert main(["bench", "frames"]) == 2
    assert "valid: all, control" in capsys.readouterr().err


def _scaling_figures() -> dict:
    """A small scaling result: local on one worker, Ray on two, two suite lengths each."""
    runs = [
        {"backend": b, "workers": w, "scenarios": 1, "episodes_per_scenario": n, "jobs": n}
        | {"wall_s": fixed + n * per, "episodes_per_min": n / (fixed + n * per) * 60}
        for b, w, fixed, per in (("local", 1, 0.0, 6.0), ("ray", 2, 10.0, 3.0))
        for n in (2, 4)
    ]
    fits = [_fit(runs, "local", 1), _fit(runs, "ray", 2)]
    return {"scenarios": ["pouring/nominal.yaml"], "runs": runs, "fits": fits} | {
        "suite_runs": len(runs),
        "cpu_count": 2,
        "load_average": [0.5, 2.1],
    }


def test_the_scaling_fit_recovers_fixed_cost_and_cost_per_episode():
    figures = _scaling_figures()
    ray = figures["fits"][1]
    assert ray["fixed_s"] == pytest.approx(10.0) and ray["per_episode_s"] == pytest.approx(3.0)
    block = scaling_block(figures, "x.json")
    assert "| ray | 2 | 1 | 4 | 22.0 | 10.9 | 1.09 |" in block  # 24 s on one worker / 22 s


def test_the_scaling_page_is_written_from_its_results_file(tmp_path):
    source, page = tmp_path / "scaling.json", tmp_path / "page.md"
    source.write_text(json.dumps(_scaling_figures()))
    page.write_text(f"# Speed\n\n{BEGIN}\nold table\n{END}\n\nafter\n")
    args = ["bench", "scaling", "--from", str(source), "--page", str(page)]
    assert main(args) == 0
    text = page.read_text()
    assert "old table" not in text and "| local | 1 | 6.0 |" not in text
    assert "| local | 1 | 0.0 | 6.00 |" in text and text.endswith("after\n")


def test_the_performance_page_shows_its_scaling_results_file():
    # docs/performance.md's table is made from docs/results/scaling/bench_scaling.json, never typed.
    source = REPO / "docs" / "results" / "scaling" / "bench_scaling.json"
    text = (REPO / "docs" / "performance.md").read_text()
    block = text.split(BEGIN, 1)[1].split(END, 1)[0]
    figures = check_measured(json.loads(source.read_text()), "scaling")
    assert (
        block.strip() == scaling_block(figures, "docs/results/scaling/bench_scaling.json").strip()
    )
