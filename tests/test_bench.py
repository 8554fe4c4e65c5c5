"""A benchmark that measured nothing fails instead of printing NaN, and the in-loop frame
benchmark times the renders and the VLM the loop really runs."""

import math

import pytest

from demo.bench.benchmarks import BenchmarkError, check_measured, frame_cost
from demo.cli.main import main
from demo.run.rollout import load_inputs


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
