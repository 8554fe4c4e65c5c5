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
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from demo.batch.suite import plan_jobs, run_jobs
from demo.bench.controller_checks import bench_control
from demo.bench.env_overhead import env_overhead
from demo.bench.profiling import format_profile, profile_episode
from demo.bench.scaling import measure_scaling, scaling_block
from demo.config.loader import resolve_config_path
from demo.config.scenario import Scenario
from demo.errors import UserError
from demo.parallel import stop_fork_server
from demo.run.rollout import Harness, Rollout, RunInputs, build_rollout, load_inputs
from detectors import bench as dbench


class BenchmarkError(UserError):
    """A benchmark measured nothing, or a figure is not a finite number."""


# Figures that count what was timed (frames, steps, runs, jobs, simulated seconds, profiled
# functions): 0 or less means the benchmark saw nothing of what it names.
COUNTS = (
    "frames",
    "arm_frames",
    "repeats",
    "steps",
    "sim_seconds",
    "suite_jobs",
    "profiled_functions",
    "suite_runs",
)


def check_measured(figures: dict, row: str = "") -> dict:
    """``figures`` if each count is above zero and every number in them is finite.

    Nested dicts and lists (a profile's parts, the GMR grid, spreads) are checked too.

    Raises:
        BenchmarkError: Naming the figure that measured nothing (a count of 0), is NaN or
            infinite, or the row whose figures are empty: a benchmark that timed nothing must
            fail, not print NaN.
    """
    where = f"bench {row}: " if row else "bench: "
    if not figures:
        raise BenchmarkError(f"{where}no figures: the benchmark measured nothing")
    _check(figures, where, "")
    return figures


def _check(value: object, where: str, name: str) -> None:
    """Raise :class:`BenchmarkError` on a count <= 0 or a non-finite number in ``value``."""
    if isinstance(value, dict):
        for key, item in value.items():
            if key in COUNTS and isinstance(item, int | float) and not item > 0:
                raise BenchmarkError(f"{where}{key} is {item}: the benchmark timed nothing")
            _check(item, where, f"{name}.{key}" if name else str(key))
    elif isinstance(value, list | tuple):
        for item in value:
            _check(item, where, name)
    elif isinstance(value, float) and not math.isfinite(value):
        raise BenchmarkError(f"{where}{name} is {value}: nothing was measured for it")


@dataclass(frozen=True)
class BenchSizes:
    """How much each benchmark measures. The defaults give the published figures; tiny sizes
    (a test's) run every row in seconds.

    Attributes:
        repeats: Interleaved repeats of each compared pair (ratios: the median per-pair ratio
            and its spread [min, max]).
        control_steps: Physics steps per control measurement.
        episode_seconds: Simulated s per timed episode (None: the whole episode).
        arm_frames: Start-scene frames per arm in the decimated / full-mesh comparison.
        suite_episodes: Episodes per suite-throughput run (at least 2, so both workers run).
    """

    repeats: int = 3
    control_steps: int = 5000
    episode_seconds: float | None = None
    arm_frames: int = 40
    suite_episodes: int = 4

    def __post_init__(self) -> None:
        if self.repeats < 1 or self.control_steps < 1 or self.arm_frames < 1:
            raise BenchmarkError("bench: repeats, steps and frames must be at least 1")
        if self.suite_episodes < 2:
            raise BenchmarkError("bench: --suite-episodes must be at least 2 (two workers)")
        if self.episode_seconds is not None and not self.episode_seconds > 0.0:
            raise BenchmarkError("bench: --seconds must be above 0")


def _open_loop(
    inputs: RunInputs,
    episode: int,
    monitor: bool = True,
    scenario: Scenario | None = None,
    seconds: float | None = None,
    record: bool = False,
) -> Rollout:
    """An open-loop rollout of ``scenario`` (default the inputs'), with or without its monitor
    and its per-tick recorder, ending after ``seconds`` of simulated time if given: what the
    speed figures time."""
    harness = Harness(monitor=monitor, record=record, time_limit=seconds)
    scenario = scenario or inputs.scenario
    return build_rollout(
        scenario, inputs.task, inputs.models, episode, policy="none", harness=harness
    )


def _rtf(inputs: RunInputs, monitor: bool, seconds: float | None, episode: int = 0) -> float:
    """Sim seconds per wall second of one open-loop episode (open loop so that every run lasts
    the whole task): with ``monitor`` the scenario's monitor, camera and per-tick recorder (the
    production settings), else neither monitor nor recorder. Both time the loop alone, not
    the world's construction."""
    with _open_loop(inputs, episode, monitor=monitor, seconds=seconds, record=monitor) as rollout:
        t = time.perf_counter()
        rollout.run()
        wall = time.perf_counter() - t
        return rollout.world.time / wall


def _median_and_spread(name: str, values: list[float]) -> dict:
    """``name``: the median of repeated runs; ``name_spread``: their [min, max]."""
    return {name: float(np.median(values)), f"{name}_spread": [min(values), max(values)]}


def _interleaved(names: tuple[str, str], ratio: str, runs: tuple, repeats: int) -> dict:
    """Run the two measurements ``runs`` alternately ``repeats`` times (a, b, a, b, ...), so a
    noisy neighbour slows both alike: each one's median and spread, and the median and spread
    of the per-pair ratio b / a."""
    a_values, b_values = [], []
    for _ in range(repeats):
        a_values.append(runs[0]())
        b_values.append(runs[1]())
    ratios = [b / a for a, b in zip(a_values, b_values, strict=True)]
    return {
        **_median_and_spread(names[0], a_values),
        **_median_and_spread(names[1], b_values),
        **_median_and_spread(ratio, ratios),
    }


def _closed_loop(inputs: RunInputs, sizes: BenchSizes = BenchSizes()) -> dict:
    """Sim seconds per wall second of an episode with the full monitor and without one,
    interleaved: medians, their spreads, and the median per-pair ratio (without / with)."""
    seconds = sizes.episode_seconds
    figures = _interleaved(
        ("closed_loop_rtf", "no_monitor_rtf"),
        "monitor_overhead_ratio",
        (lambda: _rtf(inputs, True, seconds), lambda: _rtf(inputs, False, seconds)),
        sizes.repeats,
    )
    return {**figures, "repeats": sizes.repeats}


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
    """ms per 80x80 camera frame (the scenario's size) over one open-loop episode (or its first
    ``seconds``) with the scenario's production settings: rendering (the liquid's markers
    included) and the VLM's inference, medians over the episode's frames (the arm's share of
    the picture changes along the task).

    Raises:
        BenchmarkError: The scenario's monitor has no VLM expert (no frame to time).
    """

    with _open_loop(inputs, episode, seconds=seconds) as rollout:
        if rollout.monitor is None or "vlm" not in rollout.monitor.experts:
            raise BenchmarkError(
                f"bench frame: scenario {inputs.scenario.name} has no VLM expert: no frame to time"
            )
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
    if n == 0:  # the loop drew no frame through the timed calls: say so, never a NaN median
        return {"frames": 0}
    # A frame's render without the whole-scene copy, which each frame timed apart
    render_ms = 1e3 * (np.array(render.seconds[:n]) - np.array(whole.seconds[:n]))
    vlm_ms = 1e3 * np.array(vlm.seconds[:n])
    kept_ms, whole_ms = (1e3 * float(np.median(t.seconds)) for t in (production, whole))
    return {
        "frames": n,
        "frame_height_width": [camera.config.height, camera.config.width],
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
    meshes (``robot.visual``), rendered alternately in one process, and the median and spread
    of the per-frame ratios: the ratio holds on a noisy machine. The start scene, not an
    episode: both arms must show the same picture."""

    def rollout(scenario):
        return _open_loop(inputs, 0, monitor=False, scenario=scenario)

    def timed(robot) -> float:
        t = time.perf_counter()
        robot.render()
        return 1e3 * (time.perf_counter() - t)

    with rollout(inputs.scenario) as decimated:
        full_robot = replace(decimated.world.robot.panda.config, visual="full")
        with rollout(replace(inputs.scenario, robot=full_robot)) as full:
            figures = _interleaved(
                ("start_scene_render_ms_decimated_arm", "start_scene_render_ms_full_arm"),
                "full_to_decimated_render_ratio",
                (lambda: timed(decimated.world.robot), lambda: timed(full.world.robot)),
                frames,
            )
    return {**figures, "arm_frames": frames}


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


def _closed_loop_busy(inputs: RunInputs, sizes: BenchSizes = BenchSizes()) -> dict:
    """The closed loop's speed beside two busy processes against idle, interleaved (idle, busy,
    idle, ...): medians, spreads and the median per-pair ratio busy / idle."""
    seconds = sizes.episode_seconds

    def busy() -> float:
        with BusyNeighbours(2):
            return _rtf(inputs, True, seconds)

    figures = _interleaved(
        ("closed_loop_rtf_idle", "closed_loop_rtf_two_busy"),
        "busy_to_idle_ratio",
        (lambda: _rtf(inputs, True, seconds), busy),
        sizes.repeats,
    )
    return {**figures, "repeats": sizes.repeats}


def _suite_rate(scenario_path: Path, episodes: int, workers: int) -> float:
    """Episodes per minute of one ``suite`` run of ``episodes`` open-loop pairs on ``workers``
    worker processes (one: in this process, as ``moe-demo suite --workers 1`` runs), start-up
    of the workers and the results file included."""
    stop_fork_server()  # each run starts its workers as a new command would
    with tempfile.TemporaryDirectory() as tmp:
        jobs = plan_jobs([str(scenario_path)], episodes, "none")
        t = time.perf_counter()
        done = sum(1 for _ in run_jobs(jobs, Path(tmp) / "r.jsonl", workers, progress=False))
        return done / (time.perf_counter() - t) * 60


def _suite_throughput(scenario_path: Path, sizes: BenchSizes = BenchSizes()) -> dict:
    """Suite throughput on one and two workers, interleaved: episodes per minute and the
    median per-pair speed-up of two workers over one."""
    episodes = sizes.suite_episodes
    figures = _interleaved(
        ("suite_episodes_per_min_1", "suite_episodes_per_min_2"),
        "suite_speedup_2_workers",
        (
            lambda: _suite_rate(scenario_path, episodes, 1),
            lambda: _suite_rate(scenario_path, episodes, 2),
        ),
        sizes.repeats,
    )
    return {**figures, "suite_jobs": episodes, "suite_repeats": sizes.repeats}


# What ``bench`` measures.
BENCHMARKS = (
    "all",
    "control",
    "closed_loop",
    "frame",
    "busy",
    "suite",
    "scaling",
    "profile",
    "env",
)


def run_bench(
    what: str = "all", scenario: str = "pouring/nominal.yaml", sizes: BenchSizes = BenchSizes()
) -> dict:
    """The figures of ``what`` (:data:`BENCHMARKS`; docs/performance.md lists each one's), each
    checked by :func:`check_measured`.

    Raises:
        BenchmarkError: A figure measured nothing or is not a finite number.
    """
    if what not in BENCHMARKS:
        raise UserError(f"unknown benchmark {what!r}; valid: {', '.join(BENCHMARKS)}")
    return check_measured(_figures(what, scenario, sizes), what)


def _figures(what: str, scenario: str, sizes: BenchSizes) -> dict:
    """The unchecked figures of :func:`run_bench`."""
    seconds = sizes.episode_seconds
    if what in ("closed_loop", "frame", "busy"):
        inputs = load_inputs(Path(scenario))
        if what == "closed_loop":
            figures = _closed_loop(inputs, sizes)
        elif what == "frame":
            figures = frame_cost(inputs, seconds=seconds)
            figures.update(_arm_render_ab(inputs, sizes.arm_frames))
        else:
            figures = _closed_loop_busy(inputs, sizes)
        return {**figures, "cpu_count": os.cpu_count()}
    if what == "suite":
        figures = _suite_throughput(resolve_config_path(scenario), sizes)
        return {**figures, "cpu_count": os.cpu_count()}
    if what == "profile":
        return profile_episode(scenario, seconds=seconds)
    if what == "env":  # the Gymnasium environment against the rollout, same episode
        return {**env_overhead(scenario, sizes.repeats), "cpu_count": os.cpu_count()}
    if what == "scaling":  # its own scenarios: one of each task
        return {**measure_scaling(), "cpu_count": os.cpu_count()}
    control = bench_control(sizes.control_steps, sizes.repeats)
    if what == "control":
        return {**control, "cpu_count": os.cpu_count()}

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
        **{k: v for k, v in control.items() if not k.startswith("ratio")},
        "controlled_vs_physics_ratio": control["ratio"],
        "controlled_vs_physics_ratio_spread": control["ratio_spread"],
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
        figures.update(_closed_loop(inputs, sizes))
        figures.update(frame_cost(inputs, seconds=seconds))
        figures.update(_arm_render_ab(inputs, sizes.arm_frames))
        # Physics steps the closed loop gets through per wall second, against bare physics
        # steps of the controller benchmark's world (the arm alone).
        figures["closed_loop_vs_bare_physics"] = (
            figures["closed_loop_rtf"]
            * inputs.scenario.rates.physics_hz
            / control["physics_steps_per_s"]
        )
        figures.update(_closed_loop_busy(inputs, sizes))
        figures.update(_suite_throughput(path, sizes))
    figures["cpu_count"] = os.cpu_count()
    return figures


def print_bench(figures: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(figures))
        return
    if "parts" in figures:  # a profile
        print(format_profile(figures))
        return
    if "runs" in figures:  # scaling
        print(scaling_block(figures, "this run"))
        return
    for name, value in figures.items():
        if name == "gmr_scaling":
            print(
                "  GMR step (us) by K x dim: "
                + ", ".join(f"{r['K']}x{r['dim']}={r['step_us']:.0f}" for r in value)
            )
        elif isinstance(value, float):
            print(f"  {name:>30}: {value:,.3f}")
        elif isinstance(value, list) and all(isinstance(v, float) for v in value):
            print(f"  {name:>30}: [{', '.join(f'{v:,.3f}' for v in value)}]")
        else:
            print(f"  {name:>30}: {value}")
