"""A task executor of its own, watched by the monitor through its public API alone.

This is what plugging the monitor into your robot looks like. The executor here is not the
project's (no DMPs, no ``skills.executor``): it drives the simulated Panda through a task's
keyframes (``scenarios/tasks/TASK.yaml``) along minimum-jerk segments, under the arm's
Cartesian impedance controller. The monitor is built from a model directory and knows nothing
of this loop: each tick the executor measures the arm, computes the features that
``monitor.expects()`` lists (in the units and frames it names), hands over a camera frame when
one is due, and stops the arm when the decision says anomaly.

    .venv/bin/python examples/scripted_executor.py scenarios/pouring/nominal.yaml
    .venv/bin/python examples/scripted_executor.py scenarios/pouring/overshoot.yaml --seed 3
    .venv/bin/python examples/scripted_executor.py scenarios/box_grasping/nominal.yaml

The scenario file gives the simulated scene only (its anomaly, randomisation, rates and
camera); the monitor is ``Monitor.from_directory("models/TASK")``.

The shipped GMR was trained on the project's own DMP executions, and the paper's thresholds
admit only courses within their spread: this executor's nominal pour lies a few millimetres
outside it, and the shipped GMR stops it. ``--own-gmr N`` does what a user of another
executor does: it records N nominal executions of this executor (no monitor, seeds of their
own), refits the GMR's skills on them with the shipped specs (``GMRExpert.refit``) and
monitors with that GMR beside the shipped VLM:

    .venv/bin/python examples/scripted_executor.py scenarios/pouring/nominal.yaml --own-gmr 8
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

import numpy as np

from demo.run.rollout import build_world, episode_rng, load_inputs
from detectors import Monitor, Observation
from skills.keyframes import ReferenceMotion
from skills.quaternion import pose_in_frame, quat_conjugate, quat_multiply, quat_to_rotvec

# The recorded executions' seeds: none of the scenario files' (100-2000) nor their episodes'.
RECORDING_SEEDS = 50_000


@dataclass
class SkillLog:
    """What the monitor said during one skill."""

    ticks: int = 0
    frames: int = 0
    judged_by: set = field(default_factory=set)  # experts that gave a non-abstaining answer
    alarm_t: float | None = None


def features_for(
    robot, spec: dict, progress: float, force_at_start: np.ndarray
) -> dict[str, np.ndarray]:
    """The feature groups one skill's monitor reads, from the arm's measurements.

    ``spec`` is ``monitor.expects()[skill]``: ``pos_rel`` (m) and ``rot_rel`` (rad, rotation
    vector from the skill's reference orientation) are the TCP pose in the skill's feature
    frame, ``force`` (N) the external force in the base frame, ``force_change`` (N) the force
    minus ``force_at_start`` (its reading at the skill's first tick), ``held_weight`` (N) minus
    that reading's z component, ``progress`` in [0, 1].
    """
    p, q = robot.tcp_pose()
    p_obj, q_obj = robot.object_pose(spec["feature_frame"])
    p_rel, q_rel = pose_in_frame(p, q, p_obj, q_obj)
    q_ref = np.asarray(spec["reference_orientation"])
    measured = {
        "pos_rel": p_rel,
        "rot_rel": quat_to_rotvec(quat_multiply(quat_conjugate(q_ref), q_rel)),
        "force": robot.wrench()[:3],
        "torque": robot.wrench()[3:],
        "force_change": robot.wrench()[:3] - force_at_start,
        "held_weight": -np.asarray(force_at_start, dtype=float)[2:3],
        "progress": np.array([progress]),
    }
    return {name: measured[name] for name in spec["features"]}


@dataclass
class _Execution:
    """One execution's running state: the world, the monitor and what is logged."""

    world: object
    monitor: Monitor
    expects: dict
    steps_per_tick: int
    camera_period: float | None  # s; None: no camera (recording, or a scenario without one)
    record: bool
    logs: dict[str, SkillLog]
    recorded: dict[str, list[dict]]
    next_frame_t: float = 0.0
    last_command: tuple | None = None  # (position, quaternion) the arm was last sent to

    def skill(self, skill) -> tuple | None:
        """Follow one skill's keyframes under the monitor; (skill, t, expert) if it stopped."""
        robot = self.world.robot
        robot.set_gains(np.asarray(skill.stiffness))
        keys = [(k.t, np.asarray(k.position, float), k.quaternion()) for k in skill.keyframes]
        motion = ReferenceMotion.from_keyframes(
            robot.tcp_pose(), keys, robot.object_pose(skill.object)
        )
        times = np.arange(round(motion.duration / robot.control_period) + 1)
        positions, quaternions, twists = motion.sample_many(times * robot.control_period)
        self.monitor.reset(skill.id)
        force_at_start = None  # the skill's first tick sets it
        for i in range(len(times)):
            robot.command(positions[i], quaternions[i], twists[i])
            self.last_command = (positions[i], quaternions[i])
            robot.step()
            if (i + 1) % self.steps_per_tick:
                continue
            progress = min(1.0, (i + 1) / (len(times) - 1))
            if force_at_start is None:
                force_at_start = robot.wrench()[:3].copy()
            stopped = self._tick(skill.id, progress, force_at_start)
            if stopped:
                return stopped
        return None

    def _tick(self, skill_id: str, progress: float, force_at_start: np.ndarray) -> tuple | None:
        """One monitor tick: the scene's events, a frame when due, the features, the decision."""
        robot, log, t = self.world.robot, self.logs[skill_id], self.world.robot.time()
        self.world.on_tick(skill_id, progress)  # the scene's scripted events (anomalies)
        frame = None
        if self.camera_period is not None and t + 1e-9 >= self.next_frame_t:
            frame, self.next_frame_t = robot.render(), t + self.camera_period
            log.frames += 1
        features = features_for(robot, self.expects[skill_id], progress, force_at_start)
        if self.record:
            self.recorded[skill_id].append(features)
            return None
        obs = Observation(
            t=t,
            skill=skill_id,
            description=self.expects[skill_id]["description"],
            progress=progress,
            features=features,
            frame=frame,
            tcp_pose_base=robot.tcp_pose(),
        )
        decision = self.monitor.step(obs)
        log.ticks += 1
        log.judged_by |= {n for n, o in decision.experts.items() if o.confidence > 0}
        if not decision.anomaly:
            return None
        log.alarm_t = t
        return (skill_id, t, decision.expert)


def run(
    scenario_path: str,
    seed: int | None = None,
    quiet: bool = False,
    monitor: Monitor | None = None,
    record: bool = False,
) -> dict:
    """Execute the task once under the monitor; returns per-skill logs, harm and the stop.

    Args:
        monitor: The monitor; default the task's shipped one (``Monitor.from_directory(TASK)``).
        record: Run without judging (no camera, no stop) and return each skill's features
            too (``result["features"][skill]``: group -> (T, d) array), to train on.
    """
    inputs = load_inputs(scenario_path, seed=seed, need_models=False)
    scenario, task = inputs.scenario, inputs.task
    if monitor is None:
        monitor = Monitor.from_directory(task.name)  # the shipped models of the task
    world = build_world(scenario, task, episode_rng(scenario, 0))
    execution = _Execution(
        world=world,
        monitor=monitor,
        expects=monitor.expects(),
        steps_per_tick=scenario.rates.control_steps_per_monitor,
        camera_period=scenario.camera.period if scenario.camera and not record else None,
        record=record,
        logs={skill.id: SkillLog() for skill in task.skills},
        recorded={skill.id: [] for skill in task.skills},
    )
    stopped = None
    try:
        for skill in task.skills:
            stopped = execution.skill(skill)
            if stopped:
                break
        # Stopped or done: hold the last commanded pose at rest for a second (your robot's
        # own stop), while what is in flight lands.
        world.robot.command(*execution.last_command, np.zeros(6))
        for _ in range(round(1.0 / world.robot.control_period)):
            world.robot.step()
        harm, success = world.harm(), world.success()
    finally:
        world.close()
    if not quiet:
        for skill_id, log in execution.logs.items():
            print(
                f"{skill_id:12s} {log.ticks:4d} ticks, {log.frames:3d} frames, judged by "
                f"{sorted(log.judged_by)}, alarm: {log.alarm_t}"
            )
        print(f"stopped: {stopped}; task success: {success}; harm: {harm}")
    result = {"skills": execution.logs, "stopped": stopped, "harm": harm, "success": success}
    if record:
        result["features"] = {
            skill: {group: np.stack([tick[group] for tick in ticks]) for group in ticks[0]}
            for skill, ticks in execution.recorded.items()
            if ticks
        }
    return result


def own_gmr_monitor(
    task_name: str, runs: int, first_seed: int = RECORDING_SEEDS, min_threshold: float = 2.5
) -> Monitor:
    """The task's monitor with its GMR refitted on ``runs`` nominal executions of this
    executor (``scenarios/TASK/nominal.yaml`` on seeds ``first_seed`` on), the VLM shipped.

    ``min_threshold`` floors every threshold: this program repeats its course to a fraction
    of a millimetre, so without a floor the training maxima sit below 1 (pouring, 8 runs:
    the pour's distance 0.44-0.95) and the next run's own scatter crosses them."""
    nominal = f"{task_name}/nominal.yaml"  # a shipped scenario by its name
    monitor = Monitor.from_directory(task_name)
    executions: dict[str, list[dict]] = {skill: [] for skill in monitor.experts["gmr"].skills}
    for i in range(runs):
        features = run(nominal, seed=first_seed + i, quiet=True, monitor=monitor, record=True)
        for skill, groups in features["features"].items():
            if skill in executions:
                executions[skill].append(groups)
    gmr = monitor.experts["gmr"].refit(executions, min_threshold=min_threshold)
    monitor.replace_expert("gmr", gmr)
    return monitor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", help="scenario YAML file (the simulated scene)")
    parser.add_argument("--seed", type=int, help="override the scenario's seed")
    parser.add_argument(
        "--own-gmr",
        type=int,
        metavar="N",
        help="refit the GMR on N nominal executions of this executor first",
    )
    parser.add_argument(
        "--runs",
        type=int,
        default=1,
        metavar="K",
        help="run K times, on seeds --seed (default the scenario's) to --seed + K - 1",
    )
    args = parser.parse_args()
    inputs = load_inputs(args.scenario, need_models=False)
    monitor = None
    if args.own_gmr:
        monitor = own_gmr_monitor(inputs.task.name, args.own_gmr)
    if args.runs == 1:
        run(args.scenario, args.seed, monitor=monitor)
        return
    first = inputs.scenario.seed if args.seed is None else args.seed
    stopped = spilled = 0
    for seed in range(first, first + args.runs):
        result = run(args.scenario, seed, quiet=True, monitor=monitor)
        stopped += result["stopped"] is not None
        spilled += result["harm"].get("spilled_ml", 0.0) > 0.0
        print(f"seed {seed}: stopped {result['stopped']}, task success {result['success']}")
    print(
        f"{args.runs} runs (seeds {first}-{first + args.runs - 1}): stopped {stopped}, "
        f"a drop spilled in {spilled}"
    )


if __name__ == "__main__":
    main()
