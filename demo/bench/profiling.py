"""``moe-demo bench profile``: where a closed-loop episode spends its time, by part of the loop.

One episode of the scenario runs under :mod:`cProfile` with its production settings (monitor,
camera, rates, supervisor). Each function's own time (``tottime``) is charged to a part:

* a function of the project, by its module or its name (the table in :data:`PARTS`);
* pybullet's ``stepSimulation`` to physics and ``getCameraImage`` to rendering, torch to the VLM;
* any other function outside the project (a numpy or pybullet call) to the part of whoever
  called it, edge by edge (cProfile keeps the time of every caller-callee edge), so a
  ``pybullet.calculateJacobian`` made by the controller counts as control.

Shares are of the profiled wall time; cProfile's own overhead inflates the many small Python
calls, so the shares are a map of the loop, the speed figures come from ``moe-demo bench``.
"""

from __future__ import annotations

import cProfile
import pstats
import time
from pathlib import Path

from demo.analysis.report import table
from demo.run.rollout import Harness, build_rollout, load_inputs

# Part of the loop for each project module, or for one function of it ("module:function"):
# a function's own entry wins, else the longest matching module prefix. A module mapped to None
# lends its functions to their callers (the robot's accessors serve the executor, the features
# and the controller alike).
PARTS: dict[str, str | None] = {
    "robots/sim_robot": None,
    "robots/sim_robot:step": "control",
    "robots/sim_robot:command": "control",
    "robots/sim_robot:render": "rendering",
    "robots/panda": None,
    "robots/impedance": "control",
    "robots/wrench": "control",
    "robots/disturbance": "control",
    "robots/camera": "rendering",
    "robots/pouring/scene": "set-up",
    "robots/pouring/scene:update": "rendering",  # the liquid's markers, moved before a frame
    "robots/pouring/world:before_render": "rendering",
    "robots/pouring/flow": "liquid",
    "robots/pouring/liquid": "liquid",
    "robots/pouring/world": "liquid",
    "robots/pouring/world:build_scene": "set-up",
    "robots/pouring/world:on_tick": "world (anomalies, ground truth, log values)",
    "robots/pouring/world:ground_truth": "world (anomalies, ground truth, log values)",
    "robots/pouring/world:log_values": "world (anomalies, ground truth, log values)",
    "robots/pouring/anomalies": "world (anomalies, ground truth, log values)",
    "robots/pouring/labels": "world (anomalies, ground truth, log values)",
    "robots/box_grasping": "world (anomalies, ground truth, log values)",
    "robots/task_world": "set-up",
    "robots/world": "set-up",
    "robots/kinematics": "other",
    "robots/config": "set-up",
    "detectors/vlm": "vlm",
    "detectors/gmr": "gmr",
    "detectors/monitor": "monitor (fusion, filter, checks)",
    "detectors/fusion": "monitor (fusion, filter, checks)",
    "detectors/filters": "monitor (fusion, filter, checks)",
    "detectors/contracts": "monitor (fusion, filter, checks)",
    "skills/features": "features",
    "skills/dmp": "skill (DMP, executor)",
    "skills/execution": "skill (DMP, executor)",
    "skills/executor": "skill (DMP, executor)",
    "skills/quaternion": None,
    "skills/motion": "skill (DMP, executor)",
    "skills/supervisor": "skill (DMP, executor)",
    "demo/recorder": "logging",
    "demo/": "set-up",
}
SPECIAL = {"stepSimulation": "physics", "getCameraImage": "rendering"}
REPO = Path(__file__).resolve().parents[2]  # the source root: the checkout or site-packages
UNKNOWN = "unattributed"


def _part_of(func: tuple[str, int, str]) -> str | None:
    """The part a function belongs to by itself, or None if it takes its caller's."""
    filename, _, name = func
    for key, part in SPECIAL.items():
        if key in name:
            return part
    parts = filename.replace("\\", "/").split("/")
    if "torch" in parts:
        return "vlm"
    if filename.startswith(("~", "<")) or "site-packages" in parts:
        return None  # a builtin or a library: its caller's part
    try:
        rel = Path(filename).resolve().relative_to(REPO).with_suffix("").as_posix()
    except ValueError:
        return None
    function = f"{rel}:{name}"
    if function in PARTS:
        return PARTS[function]
    modules = [k for k in PARTS if ":" not in k and rel.startswith(k)]
    return PARTS[max(modules, key=len)] if modules else UNKNOWN


def shares(stats: pstats.Stats) -> dict[str, float]:
    """Seconds of own time per part (see the module docstring)."""
    raw = stats.stats  # func -> (cc, nc, tt, ct, callers{caller: (cc, nc, tt, ct)})
    memo: dict = {}

    def part(func: tuple, seen: frozenset) -> dict[str, float]:
        """How ``func``'s own time splits over parts, as fractions."""
        if func in memo:
            return memo[func]
        own = _part_of(func)
        if own is not None:
            memo[func] = {own: 1.0}
            return memo[func]
        callers = raw.get(func, (0, 0, 0.0, 0.0, {}))[4]
        total = sum(edge[2] for edge in callers.values())
        if not callers or total <= 0.0 or func in seen:
            return {UNKNOWN: 1.0}
        split: dict[str, float] = {}
        for caller, edge in callers.items():
            for p, frac in part(caller, seen | {func}).items():
                split[p] = split.get(p, 0.0) + frac * edge[2] / total
        memo[func] = split
        return split

    out: dict[str, float] = {}
    for func, (_, _, tt, _, _) in raw.items():
        for p, frac in part(func, frozenset()).items():
            out[p] = out.get(p, 0.0) + tt * frac
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def profile_episode(scenario_path: str, episode: int = 0, seconds: float | None = None) -> dict:
    """Profile one episode of ``scenario_path`` (its first ``seconds`` of simulated time if
    given): per part its seconds and share of the total."""

    inputs = load_inputs(scenario_path)
    scenario = inputs.scenario
    profiler = cProfile.Profile()
    t0 = time.perf_counter()
    profiler.enable()  # the world's construction too: the part "set-up"
    with build_rollout(
        scenario, inputs.task, inputs.models, episode, harness=Harness(time_limit=seconds)
    ) as rollout:
        rollout.run()
        sim_seconds = rollout.world.time
    profiler.disable()
    wall = time.perf_counter() - t0
    stats = pstats.Stats(profiler)
    seconds_per_part = shares(stats)
    total = sum(seconds_per_part.values())
    return {
        "scenario": scenario.name,
        "episode": episode,
        "policy": rollout.supervisor.type,
        "sim_seconds": sim_seconds,
        "profiled_wall_seconds": wall,
        "profiled_functions": len(stats.stats),
        "parts": {p: {"seconds": s, "share": s / total} for p, s in seconds_per_part.items()},
    }


def format_profile(result: dict) -> str:

    rows = [
        [p, f"{v['seconds']:.2f}", f"{100 * v['share']:.1f} %"] for p, v in result["parts"].items()
    ]
    head = (
        f"{result['scenario']} episode {result['episode']} (policy {result['policy']}): "
        f"{result['sim_seconds']:.1f} sim s in {result['profiled_wall_seconds']:.1f} wall s "
        "under cProfile"
    )
    return head + "\n" + table(rows, ["part", "own time s", "share"])
