"""The per-tick episode log: every monitor tick's decision, expert outputs and world state.

The log is a dict of equal-length column arrays, written as an ``.npz`` per run:

* ``t`` (s since the episode began), ``skill`` (index into ``skill_names``, the task's skill
  ids in order; ``skill_descriptions`` holds their descriptions), ``progress``
  (of the running skill, in [0, 1]), ``phase`` (index into :data:`PHASES`), ``attempt`` (the
  running skill's try: 0 the first, k its k-th retry under ``recover``), ``execution`` (the
  monitored skill execution the tick belongs to: the monitor's filter restarts with each),
  ``ground_truth`` (0/1, from simulator state), ``harmed`` (0/1: a harm figure past its limit
  by this tick, :meth:`robots.task_world.TaskWorld.harmed`);
* ``moe/raw``, ``moe/anomaly`` (filtered), ``moe/confidence``, ``moe/expert`` (index into the
  experts, -1 if none); per expert ``NAME/anomaly``, ``NAME/confidence`` and its details
  (e.g. ``gmr/force/D_M``);
* ``world/KEY``: the world's :meth:`robots.task_world.TaskWorld.log_values`;
* ``feature/GROUP``: each feature group, shape (T, n);
* ``tcp_pose_base`` (T, 7): the hand's pose in the base frame as the monitor saw it
  (``Observation.tcp_pose_base``: position m, then quaternion x, y, z, w; NaN where none);
* ``off_course/GROUP`` (0/1), for each group some tick marked off the course
  (``Observation.off_course``: a resumed skill's wait at its retreat pose);
* with sensor faults in the scenario: ``fault/SENSOR`` (0/1, the ground truth: a fault of
  :mod:`robots.faults` active on that sensor); where the monitor found a failing input:
  ``moe/sensor_fault`` and ``moe/blind`` (0/1), ``sensor_fault/SENSOR`` (0/1) and
  ``sensor_fault/SENSOR_amount`` (in the fault's unit,
  :class:`detectors.sensor_health.SensorFault`; NaN where none);
* ``pred/METHOD``: each method's filtered decision (added when the log is written);
* with frames logged (``moe-demo run`` by default, ``suite --log-frames``): ``frames``
  (N, H, W, 3) uint8, every frame the monitor saw, ``frame_tick`` (N,) the tick it
  arrived at and, where a frame arrived after it was taken (a camera's latency, a late
  frame), ``frame_t`` (N,) the s each was taken at; ``meta``: a JSON string naming the
  scenario, episode, split, policy, the monitor's settings and the model directory, so
  ``moe-demo replay`` can rebuild the monitor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.faults import SENSORS, FaultySensors
from robots.task_world import TaskWorld
from skills.executor import Tick

PHASES = ("skill", "reaction", "settle", "recovery")  # skills.executor.Phase


def executions(log: dict[str, np.ndarray]) -> np.ndarray:
    """Each tick's monitored skill execution (the monitor's filter restarts with each); a log
    written before retries existed has none, and there every skill was one execution."""
    return log.get("execution", log["skill"])


@dataclass(frozen=True)
class WorldState:
    """What the log keeps of the world at a tick, from simulator state: the ground truth
    (anomalous now), whether a harm figure is past its limit, and the world's log values."""

    ground_truth: bool
    harmed: bool
    values: dict[str, float]

    @classmethod
    def of(cls, world: TaskWorld) -> WorldState:
        """The world's state now."""
        return cls(world.ground_truth(), world.harmed(), world.log_values())


class EpisodeRecorder:
    """A post-tick hook that keeps every tick of an episode, for the ``.npz`` log.

    Called with a tick, it reads the world at once (the hook runs at the tick); a caller that
    sees its ticks later (:mod:`demo.envs`) keeps each tick's :class:`WorldState` and hands
    both to :meth:`record`. ``faults``: the robot's sensor-fault layer, whose windows are the
    ``fault/SENSOR`` ground truth.
    """

    def __init__(
        self,
        world: TaskWorld | None,
        skills: list[str],
        keep_frames: bool = False,
        faults: FaultySensors | None = None,
    ):
        self.world = world
        self.faults = faults
        self.skills = skills
        self.keep_frames = keep_frames
        self.rows: list[dict[str, float]] = []
        self.features: dict[str, list[np.ndarray]] = {}
        self.tcp_poses: list[np.ndarray] = []  # (7,) per tick, NaN where the tick had none
        # (row, image, capture time s or None: taken at its tick)
        self.frames: list[tuple[int, np.ndarray, float | None]] = []
        self.descriptions: dict[str, str] = {}  # skill id -> the description the monitor saw

    def __call__(self, tick: Tick) -> None:
        self.record(tick, WorldState.of(self.world))

    def record(self, tick: Tick, state: WorldState) -> None:
        """Keep ``tick`` with the world's state at that tick."""
        row: dict[str, float] = {
            "t": tick.t,
            "skill": float(self.skills.index(tick.skill)),
            "progress": tick.progress,
            "phase": float(PHASES.index(tick.phase)),
            "attempt": float(tick.attempt),
            "execution": float(tick.execution),
            "ground_truth": float(state.ground_truth),
            "harmed": float(state.harmed),
        }
        decision = tick.decision
        if decision is not None:
            row["moe/raw"] = float(decision.raw)
            row["moe/anomaly"] = float(decision.anomaly)
            row["moe/confidence"] = decision.confidence
            names = list(decision.experts)
            row["moe/expert"] = (
                float(names.index(decision.expert)) if decision.expert in names else -1.0
            )
            for name, out in decision.experts.items():
                row[f"{name}/anomaly"] = float(out.anomaly)
                row[f"{name}/confidence"] = out.confidence
                for key, value in out.details.items():
                    row[f"{name}/{key}"] = float(value)
            if decision.unfamiliarities or decision.unfamiliar:
                # Written only where there is something new, so logs of familiar runs keep
                # their columns; a flag missing at a tick reads 0 (arrays()).
                row["moe/unfamiliar"] = float(decision.unfamiliar)
                for part in decision.unfamiliarities:
                    key = part.part.split(" ")[0]
                    row[f"{part.expert}/unfamiliar"] = 1.0
                    row[f"{part.expert}/unfamiliar_{key}"] = part.amount
            if decision.sensor_faults or decision.blind:
                row["moe/sensor_fault"] = float(decision.sensor_fault)
                row["moe/blind"] = float(decision.blind)
                for fault in decision.sensor_faults:
                    row[f"sensor_fault/{fault.sensor}"] = 1.0
                    row[f"sensor_fault/{fault.sensor}_amount"] = fault.amount
        if self.faults is not None:
            active = {f.sensor for f in self.faults.active(tick.t)}
            for sensor in SENSORS:
                row[f"fault/{sensor}"] = float(sensor in active)
        for key, value in state.values.items():
            row[f"world/{key}"] = float(value)
        for group in tick.observation.off_course:
            row[f"off_course/{group}"] = 1.0
        self.rows.append(row)
        self.descriptions.setdefault(tick.skill, tick.observation.description)
        for name, value in tick.observation.features.items():
            self.features.setdefault(name, []).append(np.asarray(value, float))
        pose = tick.observation.tcp_pose_base
        self.tcp_poses.append(np.full(7, np.nan) if pose is None else np.concatenate(pose))
        if self.keep_frames and tick.observation.frame is not None:
            observation = tick.observation
            self.frames.append((len(self.rows) - 1, observation.frame, observation.frame_t))

    def arrays(self) -> dict[str, np.ndarray]:
        """Column arrays; a value missing at some ticks (an expert abstaining) is NaN there,
        a flag (``off_course/``, ``.../unfamiliar``, sensor faults) 0."""
        keys = sorted({k for row in self.rows for k in row})
        out = {
            k: np.array([row.get(k, 0.0 if _is_flag(k) else np.nan) for row in self.rows])
            for k in keys
        }
        for name, values in self.features.items():
            out[f"feature/{name}"] = np.asarray(values)
        if any(np.isfinite(pose).all() for pose in self.tcp_poses):
            out["tcp_pose_base"] = np.asarray(self.tcp_poses)
        out["skill_names"] = np.array(self.skills)
        out["skill_descriptions"] = np.array([self.descriptions.get(s, "") for s in self.skills])
        return out

    def frame_arrays(self) -> dict[str, np.ndarray]:
        """The kept frames as ``frames`` (N, H, W, 3) uint8 and ``frame_tick`` (N,) int, and
        ``frame_t`` (N,) s, when each was taken, if any arrived after it was taken."""
        if not self.frames:
            return {"frames": np.zeros((0, 0, 0, 3), np.uint8), "frame_tick": np.zeros(0, int)}
        ticks, frames, taken = zip(*self.frames, strict=True)
        out = {"frames": np.stack(frames), "frame_tick": np.asarray(ticks, int)}
        if any(t is not None for t in taken):
            # Written only for late frames, so that the logs of a camera without a latency
            # keep their arrays.
            out["frame_t"] = np.array(
                [self.rows[i]["t"] if t is None else t for i, t in zip(ticks, taken, strict=True)]
            )
        return out


def _is_flag(key: str) -> bool:
    """A column that is 0 where a tick did not write it: off-course and unfamiliar flags."""
    return (
        key.startswith("off_course/")
        or (key.startswith("sensor_fault/") and not key.endswith("_amount"))
        or key.endswith("/unfamiliar")
        or key in ("moe/sensor_fault", "moe/blind")
    )
