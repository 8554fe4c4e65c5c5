"""``moe-demo bench``: performance figures measured side by side in one run, as ratios.

Everything that is compared is measured in the same process, alternately where it matters, so
the ratios hold on a shared, noisy machine even when the absolute numbers move.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from demo.batch.suite import plan_jobs, run_jobs
from demo.bench.controller_checks import bench_control
from demo.bench.profiling import format_profile, profile_episode
from demo.config.loader import resolve_config_path
from demo.config.scenario import Scenario
from demo.errors import UserError
from demo.run.episode import run_episode
from demo.run.rollout import Harness, Rollout, RunInputs, build_rollout, load_inputs
from detectors import bench as dbench


class BenchmarkError(UserError):
    """A benchmark measured nothing, or a figure is not a finite number."""


def check_measured(figures: dict) -> dict:
    """``figures`` if each counted something and every number is finite.

    Raises:
        BenchmarkError: Naming the figure that measured nothing (a count of 0) or is NaN or
            infinite: a benchmark that timed nothing must fail, not print NaN.
    """
    for name, value in figures.items():
        if name in COUNTS and value == 0:
            raise BenchmarkError(f"bench: {name} is 0: the benchmark timed nothing")
        numbers = value if isinstance(value, list) else [value]
        for number in numbers:
            if isinstance(number, float) and not math.isfinite(number):
                raise BenchmarkError(f"bench: {name} is {value}: nothing was measured for it")
    return figures


# Figures that count what was timed: 0 means the benchmark saw nothing.
COUNTS = ("frames", "repeats")


def _open_loop(
    inputs: RunInputs,
    episode: int,
    monitor: bool = True,
    scenario: Scenario | None = None,
    seconds: float | None = None,
) -> Rollout:
    """An unrecorded open-loop rollout of ``scenario`` (default the inputs'), with or without
    its monitor, ending after ``seconds`` of simulated time if given: what the speed figures
    time."""
    harness = Harness(monitor=monitor, record=False, time_limit=seconds)
    scenario = scenario or inputs.scenario
    return build_rollout(
        scenario, inputs.task, inputs.models, episode, policy="none", harness=harness
    )


def _monitored_rtf(inputs: RunInputs, episode: int = 0) -> float:
    """Sim seconds per wall second of one episode, open loop, with the scenario's monitor and
    camera (the production settings; open loop so that every run lasts the whole task)."""

    t = time.perf_counter()
    result, _, _ = run_episode(inputs, episode, policy="none")
    return result.sim_seconds / (time.perf_counter() - t)


def _bare_rtf(inputs: RunInputs, episode: int = 0) -> float:
    """Sim seconds per wall second of the same episode with no monitor and no recorder."""
    with _open_loop(inputs, episode, monitor=False) as rollout:
        t = time.perf_counter()
        rollout.run()
        return rollout.world.time / (time.perf_counter() - t)


def _median_and_spread(name: str, values: list[float]) -> dict:
    """``name``: the median of repeated runs; ``name_spread``: their [min, max]."""
    return {name: float(np.median(values)), f"{name}_spread": [min(values), max(values)]}


def _closed_loop(inputs: RunInputs, repeats: int = 3) -> dict:
    """Sim seconds per wall second of an episode with the full monitor and without one,
    ``repeats`` times each, interleaved (with, without, with, ...) so that a noisy neighbour
    slows both alike: medians, their spreads, and the median of the per-pair ratios."""
    with_monitor, without = [], []
    for _ in range(repeats):
        with_monitor.append(_monitored_rtf(inputs))
        without.append(_bare_rtf(inputs))
    ratios = [b / w for b, w in zip(without, with_monitor, strict=True)]
    return {
        **_median_and_spread("closed_loop_rtf", with_monitor),
        **_median_and_spread("no_monitor_rtf", without),
        **_median_and_spread("monitor_overhead_ratio", ratios),
        "repeats": repeats,
    }


class _Timed:
    """Wraps a callable and keeps each call's wall time (s)."""

    def __init__(self, fn):
        self.fn, self.seconds = fn, []

    def __call__(self, *args, **kwargs):
        return self.wrapping(self.fn)(*args, **kwargs)

    def wrapping(self, fn):
        """``fn`` with its calls' wall times kept here (several callables, one record)."""

        def timed(*args, **kwargs):
            t = time.perf_counter()
            out = fn(*args, **kwargs)
            self.seconds.append(time.perf_counter() - t)
            return out

        return timed


def _time_model(model: object) -> _Timed:
    """Time every inference entry point of a VLM model into one record: the expert calls
    whichever its model file supports (with or without the pixel density)."""
    timer = _Timed(None)
    for name in ("predict", "predict_with_ood_parts", "predict_proba"):
        method = getattr(model, name, None)
        if method is not None:
            setattr(model, name, timer.wrapping(method))
    return timer


def frame_cost(inputs: RunInputs, episode: int = 0, seconds: float | None = None) -> dict:
    """ms per camera frame over one open-loop episode (or its first ``seconds``) with the
    scenario's production settings: rendering (the liquid's markers included) and the VLM's
    inference, medians over the episode's frames (the arm's share of the picture changes
    along the task)."""

    with _open_loop(inputs, episode, seconds=seconds) as rollout:
        if rollout.monitor is None or "vlm" not in rollout.monitor.experts:
            return {}
        robot, model = rollout.world.robot, rollout.monitor.experts["vlm"].model
        render = robot.render = _Timed(robot.render)
        vlm = _time_model(model)
        # Each frame drawn a second time as one render of the whole scene (no kept scenery
        # background), timed apart and compared pixel for pixel.
        camera = robot.camera
        production, whole = _Timed(camera.render), _Timed(camera.whole_scene().render)
        differing = []

        def render_both() -> np.ndarray:
            frame = production()
            differing.append(not np.array_equal(frame, whole()))
            return frame

        camera.render = render_both
        rollout.run()
    n = min(len(render.seconds), len(vlm.seconds))
    # A frame's render without the whole-scene copy, which each frame timed apart
    render_ms = 1e3 * (np.array(render.seconds[:n]) - np.array(whole.seconds[:n]))
    vlm_ms = 1e3 * np.array(vlm.seconds[:n])
    kept_ms, whole_ms = (1e3 * float(np.median(t.seconds)) for t in (production, whole))
    return {
        "frames": n,
        "render_ms_per_frame": float(np.median(render_ms)),
        "vlm_ms_per_frame_in_loop": float(np.median(vlm_ms)),
        "render_plus_vlm_ms_per_frame": float(np.median(render_ms + vlm_ms)),
        "camera_render_ms_kept_scenery": kept_ms,
        "camera_render_ms_whole_scene": whole_ms,
        "whole_scene_to_kept_scenery_ratio": whole_ms / kept_ms,
        "frames_differing_from_whole_scene": int(sum(differing)),
    }


def _arm_render_ab(inputs: RunInputs, frames: int = 40) -> dict:
    """ms per frame of the scenario's start scene with the decimated arm and with the full
    meshes (``robot.visual``), rendered alternately in one process: the ratio holds on a noisy
    machine. The start scene, not an episode: both arms must show the same picture."""

    def rollout(scenario):
        return _open_loop(inputs, 0, monitor=False, scenario=scenario)

    with rollout(inputs.scenario) as decimated:
        full_robot = replace(decimated.world.robot.panda.config, visual="full")
        with rollout(replace(inputs.scenario, robot=full_robot)) as full:
            robots = {"decimated": decimated.world.robot, "full": full.world.robot}
            times: dict[str, list[float]] = {name: [] for name in robots}
            for _ in range(frames):
                for name, robot in robots.items():
                    t = time.perf_counter()
                    robot.render()
                    times[name].append(time.perf_counter() - t)
    ms = {name: 1e3 * float(np.median(v)) for name, v in times.items()}
    return {
        "start_scene_render_ms_decimated_arm": ms["decimated"],
        "start_scene_render_ms_full_arm": ms["full"],
        "full_to_decimated_render_ratio": ms["full"] / ms["decimated"],
    }


BUSY_SECONDS = 300.0  # s: the busy neighbours end by themselves after this, whatever happens


class BusyNeighbours:
    """``n`` other processes spinning on the CPU while the block runs (another job, a test run),
    each ending by itself after ``BUSY_SECONDS`` if this process cannot stop them."""

    def __init__(self, n: int = 2):
        self.n = n
        self.procs: list = []

    def __enter__(self) -> BusyNeighbours:

        spin = f"import time\nend = time.time() + {BUSY_SECONDS}\nwhile time.time() < end: pass"
        self.procs = [subprocess.Popen([sys.executable, "-c", spin]) for _ in range(self.n)]
        time.sleep(0.5)  # let them start spinning
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait()


def _closed_loop_busy(inputs: RunInputs) -> dict:
    """The closed loop's speed beside two busy processes, against idle, in the same run."""
    idle = _monitored_rtf(inputs)
    with BusyNeighbours(2):
        busy = _monitored_rtf(inputs)
    return {
        "closed_loop_rtf_idle": idle,
        "closed_loop_rtf_two_busy": busy,
        "busy_to_idle_ratio": busy / idle,
    }


def _suite_throughput(scenario_path: Path, episodes: int) -> dict:

    out = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            jobs = plan_jobs([str(scenario_path)], episodes, "none")
            t = time.perf_counter()
            for _ in run_jobs(jobs, Path(tmp) / "r.jsonl", workers, progress=False):
                pass
            out[f"suite_episodes_per_min_{workers}"] = len(jobs) / (time.perf_counter() - t) * 60
    out["suite_speedup_2_workers"] = (
        out["suite_episodes_per_min_2"] / out["suite_episodes_per_min_1"]
    )
    return out


# What ``bench`` measures.
BENCHMARKS = ("all", "control", "closed_loop", "frame", "busy", "profile")


def run_bench(
    what: str = "all", scenario: str = "pouring/nominal.yaml", suite_episodes: int = 4
) -> dict:
    """The figures of ``what``: ``control``, ``closed_loop`` (sim seconds per wall second of the
    scenario's episodes with and without the monitor), ``frame`` (render and VLM ms per camera
    frame), ``busy`` (the closed loop idle and beside two busy processes) or ``all``."""

    if what in ("closed_loop", "frame", "busy"):
        inputs = load_inputs(Path(scenario))
        if what == "closed_loop":
            figures = _closed_loop(inputs)
        elif what == "frame":
            figures = {**frame_cost(inputs), **_arm_render_ab(inputs)}
        else:
            figures = _closed_loop_busy(inputs)
        return check_measured({**figures, "cpu_count": os.cpu_count()})
    if what == "profile":
        return profile_episode(scenario)
    control = bench_control()
    if what == "control":
        return control

    gmr = dbench.bench_gmr_vs_package(10, 6, 3)
    vlm = dbench.bench_vlm((64, 64), threads=1)
    monitor = dbench.bench_monitor((64, 64), threads=1)
    grid = dbench.bench_gmr_grid()
    figures = {
        "gmr_step_us": gmr["ours_us"],
        "gmr_package_step_us": gmr["gmr_package_us"],
        "gmr_speedup_vs_gmr_package": gmr.get("speedup"),
        "gmr_max_abs_diff": gmr["max_abs_diff"],
        "vlm_ms_per_frame": vlm["ms_per_frame"],
        "monitor_step_us": monitor["step_no_frame_us"],
        "monitor_step_with_frame_us": monitor["step_with_frame_us"],
        **{k: v for k, v in control.items() if k != "ratio"},
        "controlled_vs_physics_ratio": control["ratio"],
        "gmr_scaling": [
            {"K": int(k.split(",")[0][2:]), "dim": int(k.split("=")[2]), "step_us": v}
            for k, v in grid.items()
        ],
    }
    path = resolve_config_path(scenario)
    if path.exists():
        inputs = load_inputs(path)
        camera = inputs.scenario.camera
        if camera is not None:
            figures["vlm_share_of_camera_period"] = vlm["ms_per_frame"] / (1e3 * camera.period)
        figures.update(_closed_loop(inputs))
        figures.update(frame_cost(inputs))
        figures.update(_arm_render_ab(inputs))
        # Physics steps the closed loop gets through per wall second, against bare physics
        # steps of the controller benchmark's world (the arm alone).
        figures["closed_loop_vs_bare_physics"] = (
            figures["closed_loop_rtf"]
            * inputs.scenario.rates.physics_hz
            / control["physics_steps_per_s"]
        )
        figures.update(_closed_loop_busy(inputs))
        figures.update(_suite_throughput(path, suite_episodes))
    figures["cpu_count"] = os.cpu_count()
    return check_measured(figures)


def print_bench(figures: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(figures))
        return
    if "parts" in figures:  # a profile
        print(format_profile(figures))
        return
    for name, value in figures.items():
        if name == "gmr_scaling":
            print(
                "  GMR step (us) by K x dim: "
                + ", ".join(f"{r['K']}x{r['dim']}={r['step_us']:.0f}" for r in value)
            )
        elif isinstance(value, float):
            print(f"  {name:>30}: {value:,.3f}")
        else:
            print(f"  {name:>30}: {value}")
