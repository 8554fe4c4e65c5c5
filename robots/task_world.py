"""The base of every task world: a Panda in a world, objects, an anomaly, ground truth, harm.

Callbacks run in a fixed order (as in dm_control's tasks):

1. ``__init__``: build the world, the arm and :meth:`TaskWorld.build_scene` (subclass) with
   the episode's generator; randomisation is sampled here and only here.
2. every physics step: :meth:`TaskWorld.after_physics_step` (liquid, ground-truth bookkeeping).
3. every monitor tick, before the monitor runs: :meth:`TaskWorld.on_tick` with the running
   skill and its progress (timed anomalies such as a push at 40 % of a skill start here).
4. the end: :meth:`TaskWorld.harm`, :meth:`TaskWorld.success`.

Ground truth (:meth:`TaskWorld.ground_truth`) comes from simulator state only, never from a
detector. ``self.robot`` is what skills and the monitor see (the ``skills.robot.Robot``
protocol); its ``object_pose`` names are listed by each world.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from robots.camera import Camera
from robots.config import (
    CameraConfig,
    ControllerConfig,
    RandomisationConfig,
    RatesConfig,
    RobotConfig,
    SensorsConfig,
    WorldConfig,
    sample,
)
from robots.sim_robot import PandaSim
from robots.world import World


@dataclass(frozen=True)
class HarmFigure:
    """One figure of what went wrong physically, as a world declares it.

    ``name`` is its key in :meth:`TaskWorld.harm`; an episode is harmed when the value exceeds
    ``limit`` (in ``unit``); summaries over episodes ``aggregate`` it by ``sum`` (an amount,
    e.g. ml spilled) or ``max`` (a peak, e.g. N of contact force).
    """

    name: str
    unit: str
    limit: float
    aggregate: Literal["sum", "max"]
    doc: str = ""


@dataclass(frozen=True)
class SimSetup:
    """The simulation set-up of a task world (each None: its default; the robot's is the
    world's :meth:`TaskWorld.default_robot_config`)."""

    world: WorldConfig | None = None
    rates: RatesConfig | None = None
    robot: RobotConfig | None = None
    controller: ControllerConfig | None = None
    sensors: SensorsConfig | None = None
    camera: CameraConfig | None = None


class TaskWorld:
    """A task scene around a simulated Panda. Subclasses build objects and define harm.

    Args:
        config: The world-type specific configuration (a registered dataclass).
        rng: The episode's generator; everything random in the episode is drawn from it.
        anomaly: The anomaly configuration (a registered dataclass) or None for nominal.
        randomisation: What varies between episodes.
        **setup: The simulation set-up, by the names of :class:`SimSetup`'s fields
            (``world``, ``rates``, ``robot``, ``controller``, ``sensors``, ``camera``); an
            unknown name is a TypeError.
    """

    def __init__(
        self,
        config: Any,
        rng: np.random.Generator,
        anomaly: Any | None = None,
        randomisation: RandomisationConfig | None = None,
        **setup: Any,
    ):
        self.config = config
        self.rng = rng
        self.anomaly = anomaly
        self.randomisation = randomisation or RandomisationConfig()
        self.setup = SimSetup(**setup)
        # Drawn in this order (sensors, camera, light, then the scene): the order is what makes
        # an episode reproducible from its generator.
        sensors = _randomised_sensors(self.setup.sensors, self.randomisation, rng)
        self.world = World(self.setup.world, self.setup.rates)
        eye_offset, target_offset = _camera_offsets(self.randomisation, rng)
        self.robot = PandaSim(
            self.world,
            self.setup.robot or self.default_robot_config(),
            self.setup.controller,
            sensors,
            self.setup.camera,
            rng=rng,
            camera_eye_offset=eye_offset,
            camera_target_offset=target_offset,
        )
        self._jitter_light()
        self.build_scene()
        self.robot.add_step_hook(self.after_physics_step)
        self.robot.hold_current_pose()

    def _jitter_light(self) -> None:
        """Turn the camera's light direction by the randomisation's ``light_jitter``."""
        jitter = self.randomisation.light_jitter
        if self.robot.camera is not None and jitter > 0.0:
            light = np.array(self.robot.camera.light_direction)
            light = light + self.rng.uniform(-jitter, jitter, 3)
            self.robot.camera.light_direction = tuple(light.tolist())

    # --- to be provided by each world -----------------------------------------------------
    def default_robot_config(self) -> RobotConfig:
        """The arm this task uses when the scenario does not say (e.g. another tool)."""
        return RobotConfig()

    def build_scene(self) -> None:
        """Create objects (register them in ``self.robot.objects``), sample randomisation."""

    def after_physics_step(self, t: float) -> None:
        """Called after every physics step with the sim time (s)."""

    def on_tick(self, skill: str, progress: float) -> None:
        """Called every monitor tick with the running skill id and its progress in [0, 1]."""

    def ground_truth(self) -> bool:
        """True while the episode is anomalous, from simulator state (see each injector)."""
        return False

    def reperceive(self, name: str) -> None:
        """Locate the object ``name`` again, before the supervisor retries a skill: what
        ``robot.object_pose(name)`` reports from now on is what a fresh look at the scene would
        find (the injector's :meth:`robots.anomaly.Injector.on_reperceive` says what an anomaly
        does to that). Ground truth and harm do not change. Here: the injector is told, if
        the world has one; the poses stay."""
        injector = getattr(self, "injector", None)
        if injector is not None:
            injector.on_reperceive(self, name)

    def harm(self) -> dict[str, float]:
        """What went wrong physically, e.g. ``{"spilled": 12}`` or ``{"peak_force": 80.0}``."""
        return {}

    def harm_figures(self) -> tuple[HarmFigure, ...]:
        """The harm figures this world reports (:meth:`harm` holds at least these keys)."""
        return ()

    def harmed(self) -> bool:
        """True if a harm figure exceeds its limit (a spill, a force past the damage limit)."""
        values = self.harm()
        return any(values[f.name] > f.limit for f in self.harm_figures())

    def hazard_end_t(self) -> float | None:
        """s, when the process that causes the harm last acted (pouring: the last outflow);
        None if it never did or the world has none. With the supervisor's decision time it
        says how fast a reaction stopped the hazard."""
        return None

    def success(self) -> bool:
        """True if the task reached its goal (e.g. >= 90 % poured and no spill; box held)."""
        return False

    def vlm_label(self, skill: str, progress: float, camera: Camera | None = None) -> str | None:
        """The scene's action state for the VLM's training labels, from simulator state only,
        for a frame of ``camera`` (default: the monitor's; what a frame can show depends on
        where the camera stands):

        ``pre`` (the skill's effect is not reached yet and nothing went wrong), ``effect`` (its
        effect is reached), ``unsatisfied`` (a condition is violated: a spill, a missed box),
        or None when the camera cannot show the state (a spill the arm hides): such a frame is
        left out of the VLM's training, since teaching a label its pixels do not show teaches
        the classifier to guess it on frames that look nominal.
        """
        raise NotImplementedError(f"{type(self).__name__} does not label frames for the VLM")

    def log_values(self) -> dict[str, float]:
        """Scalars recorded every monitor tick in the episode log (finite floats)."""
        return {}

    # --- shared ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.world.time

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> TaskWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _randomised_sensors(
    sensors: SensorsConfig | None, r: RandomisationConfig, rng: np.random.Generator
) -> SensorsConfig:
    """The wrist sensor's settings with the episode's drawn noise and bias."""
    sensors = sensors or SensorsConfig()
    noise = sample(r.wrench_noise, rng)
    if noise > 0.0:
        sensors = replace(sensors, force_noise_std=max(sensors.force_noise_std, noise))
    if r.wrench_bias > 0.0:  # drawn only when asked for: other files keep their streams
        bias = np.add(sensors.force_bias, rng.uniform(-r.wrench_bias, r.wrench_bias, 3))
        sensors = replace(sensors, force_bias=tuple(bias.tolist()))
    return sensors


def _camera_offsets(
    r: RandomisationConfig, rng: np.random.Generator
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The episode's shifts (m) of the camera's eye and target; each is drawn only when its
    jitter is on, so that files without it keep their random streams."""
    eye = rng.uniform(-r.camera_jitter, r.camera_jitter, 3) if r.camera_jitter else None
    target = (
        rng.uniform(-r.camera_target_jitter, r.camera_target_jitter, 3)
        if r.camera_target_jitter
        else None
    )
    return eye, target
