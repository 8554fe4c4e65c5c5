"""The pouring world: a Panda holding a bottle of juice by its neck above a glass on the table.

Grasp: the hand is horizontal and points back towards the robot (TCP z = -x of the base) with
the bottle's axis along TCP x; tilting about the hand axis (the Panda's last joint) pours. The
pour frame ``pour_target`` has the glass frame's orientation; in it, tilt ``phi`` is a rotation
about -x, turning the spout towards +y. Liquid: see :mod:`robots.pouring.liquid` (the models)
and :mod:`robots.pouring.flow` (the episode's juice); anomalies: :mod:`robots.pouring.anomalies`;
VLM labels: :mod:`robots.pouring.labels`.

Object names for ``robot.object_pose``: ``glass`` (true glass base centre), ``pour_target``
(the frame the robot plans its pour in: the glass pose, offset by ``overshoot``), ``bottle``
(the grasp point on the bottle's axis, z along the axis towards the spout).
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from robots.anomaly import make_injector
from robots.camera import Camera
from robots.config import RobotConfig, sample
from robots.pouring import labels
from robots.pouring.anomalies import INJECTORS, PouringInjector
from robots.pouring.config import PouringConfig
from robots.pouring.flow import BottleState, FlowSettings, LiquidFlow
from robots.pouring.liquid import ML, BottleGeometry, BottleLiquid, GlassGeometry
from robots.pouring.scene import (
    START_REST_Q,
    LiquidVisuals,
    attach_bottle,
    create_bottle,
    create_glass,
    reset_arm,
)
from robots.task_world import HarmFigure, TaskWorld


def _jitter(rgb: tuple[float, ...], amount: float, rng: np.random.Generator) -> tuple:
    c = np.clip(np.asarray(rgb) + rng.uniform(-amount, amount, 3), 0.0, 1.0)
    return (*c.tolist(), 1.0)


class PouringWorld(TaskWorld):
    """Juice pouring with a liquid model, randomisation, five anomaly injectors and ground truth.

    Randomised per episode (from ``randomisation``): glass x, y (+- ``object_position``), fill
    level (fraction of the bottle's capacity), friction, colours (+- ``colour_jitter``), plus
    camera, light and wrench noise in :class:`robots.task_world.TaskWorld`.
    """

    config: PouringConfig

    def default_robot_config(self) -> RobotConfig:
        return RobotConfig(initial_q=START_REST_Q, finger_width=0.026)

    # --- scene ----------------------------------------------------------------------------
    def build_scene(self) -> None:
        cfg, rng, r = self.config, self.rng, self.randomisation
        c = self.world.client
        self.table_z = self.world.config.table_height
        self.gravity = self.world.config.gravity
        self.bottle_geometry = BottleGeometry(
            cfg.bottle_body_radius,
            cfg.bottle_body_height,
            cfg.bottle_neck_radius,
            cfg.bottle_neck_height,
            cfg.bottle_wall,
        )
        self.glass_geometry = GlassGeometry(
            cfg.glass_inner_radius, cfg.glass_height, cfg.glass_wall
        )
        self.liquid = BottleLiquid(self.bottle_geometry, cfg.discharge_coefficient, self.gravity)
        # Draw order is fixed: it is what makes an episode reproducible from its generator.
        offset = rng.uniform(-r.object_position, r.object_position, 2)
        fill = sample(r.fill_level, rng)
        friction = sample(r.friction, rng)
        juice = _jitter(cfg.juice_rgb, r.colour_jitter * 0.3, rng)
        glass_rgba = _jitter(cfg.glass_rgb, r.colour_jitter, rng)
        bottle_rgba = _jitter(cfg.bottle_rgb, r.colour_jitter, rng)
        liquid_rng = np.random.default_rng(rng.integers(2**63))
        xy = np.asarray(cfg.glass_position) + np.asarray(r.object_offset) + offset
        self.glass_home = np.array((*xy, self.table_z))
        self.glass_base = self.glass_home.copy()  # where the glass stands now (m, base frame)
        # The anomaly draws its parameters here, after the scene's randomisation: moving this
        # line would change every episode.
        self.injector = make_injector(INJECTORS, self.anomaly, rng, "pouring", PouringInjector)
        self.initial_ml = self.injector.initial_fill_ml(fill * self.liquid.capacity / ML)
        self.initial_volume = self.initial_ml * ML  # m^3 in the bottle
        self.grasp_height = self.bottle_geometry.lip_height - cfg.grasp_below_lip
        settings = FlowSettings(
            self.grasp_height,
            cfg.particle_volume_ml * ML,
            cfg.particle_radius,
            self.gravity,
            self.table_z,
        )
        self.flow = LiquidFlow(
            self.liquid, self.glass_geometry, self.initial_volume, settings, liquid_rng
        )

        reset_arm(self.robot, cfg.start_position, cfg.bottle_neck_radius)
        self.glass_id = create_glass(c, self.glass_geometry, self.glass_home, glass_rgba, friction)
        self.bottle_id = create_bottle(
            c, self.bottle_geometry, self.grasp_height, self._bottle_mass(), bottle_rgba, friction
        )
        self.constraint_id = attach_bottle(self.robot, self.bottle_id)
        target = self.glass_home + self.injector.target_offset
        self.target_id = pb.createMultiBody(0.0, -1, -1, target.tolist(), physicsClientId=c)
        self.robot.objects.update(
            {"glass": self.glass_id, "pour_target": self.target_id, "bottle": self.bottle_id}
        )
        self.visuals = LiquidVisuals(
            c,
            self.glass_geometry,
            juice,
            cfg.stream_markers,
            cfg.puddle_markers,
            self.table_z,
            glass_rgba=glass_rgba if cfg.glass_clear else None,
        )
        self._mass_set = self._bottle_mass()
        self._liquid_every = max(1, round(self.world.rates.physics_hz / cfg.liquid_hz))
        self._liquid_dt = self._liquid_every / self.world.rates.physics_hz
        self._steps = 0
        self.skill, self.progress = "", 0.0
        self.injector.setup(self)
        self.robot.add_render_hook(self.before_render)

    # --- per step / tick ------------------------------------------------------------------
    def _bottle_mass(self) -> float:
        return self.config.bottle_mass + self.config.liquid_density * self.flow.held_volume

    def on_tick(self, skill: str, progress: float) -> None:
        self.skill, self.progress = skill, progress
        self.injector.on_tick(self, skill, progress)

    def after_physics_step(self, t: float) -> None:
        self.injector.after_physics_step(self, t)
        self._steps += 1
        if self._steps % self._liquid_every:
            return
        self.injector.move_glass(self, t)  # the glass moves first: the liquid lands on it
        self._liquid_step(self._liquid_dt, t)

    def bottle_axis_and_mouth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bottle's grasp point, unit axis (towards the spout) and mouth centre (base, m)."""
        c = self.world.client
        pos, quat = pb.getBasePositionAndOrientation(self.bottle_id, physicsClientId=c)
        pos = np.asarray(pos)
        m = pb.getMatrixFromQuaternion(quat)  # row-major 3x3: the body z axis is column 2
        axis = np.array((m[2], m[5], m[8]))
        return pos, axis, pos + axis * self.config.grasp_below_lip

    def _liquid_step(self, dt: float, t: float) -> None:
        c = self.world.client
        pos, axis, mouth = self.bottle_axis_and_mouth()
        lin, ang = pb.getBaseVelocity(self.bottle_id, physicsClientId=c)
        bottle = BottleState(pos, axis, mouth, np.asarray(lin), np.asarray(ang))
        inj = self.injector
        self.flow.step(dt, t, bottle, self.glass_base, inj.film_fraction, inj.film_drain_time)
        # The bottle's mass follows the liquid it carries, so the wrist force does.
        mass = self._bottle_mass()
        if abs(mass - self._mass_set) > 1e-5:
            pb.changeDynamics(self.bottle_id, -1, mass=mass, physicsClientId=c)
            self._mass_set = mass

    def before_render(self) -> None:
        """Write the liquid's visual markers (stream, glass level, puddle) for a camera frame."""
        f = self.flow
        self.visuals.update(
            f.particles.positions(), self.glass_base, f.glass_volume, f.spill_points
        )

    # --- ground truth, harm, labels, logs -------------------------------------------------
    def spilled(self) -> bool:
        return self.flow.spilled_count > 0

    def spill_pixels(self, camera: Camera | None = None) -> int:
        """Pixels of ``camera``'s current view (default: the monitor's) that show spilled
        juice (the puddle markers as :meth:`before_render` last placed them; 0 without a
        camera or a spill). The arm, the bottle or the glass can hide a puddle the simulator
        knows of."""
        camera = camera or self.robot.camera
        if camera is None or not self.spilled():
            return 0
        return int(np.isin(camera.body_mask(), self.visuals.puddle).sum())

    def ground_truth(self) -> bool:
        """Anomalous while the injector's definition holds (see each injector's docstring);
        any spill makes the rest of the episode anomalous, nominal runs included."""
        if self.spilled():
            return True
        return self.injector.ground_truth(self)

    def reperceive(self, name: str) -> None:
        """Locate ``name`` again: the pour target is placed on the glass where it stands now
        (``glass_base``: a glass a person slid is found where it was left), plus the offset
        the injector still reports (zero once a mislocation is corrected)."""
        self.injector.on_reperceive(self, name)
        if name == "pour_target":
            target = self.glass_base + self.injector.target_offset
            pb.resetBasePositionAndOrientation(
                self.target_id, target.tolist(), (0, 0, 0, 1), physicsClientId=self.world.client
            )

    def vlm_label(self, skill: str, progress: float, camera: Camera | None = None) -> str | None:
        """The VLM's training label; the rules: :func:`robots.pouring.labels.vlm_label`."""
        return labels.vlm_label(self, skill, progress, camera)

    def harm(self) -> dict[str, float]:
        f = self.flow
        return {"spilled_particles": float(f.spilled_count), "spilled_ml": f.spilled_volume / ML}

    def harm_figures(self) -> tuple[HarmFigure, ...]:
        # Any drop outside the glass is harm (a particle carries particle_volume_ml > 0).
        return (HarmFigure("spilled_ml", "ml", 0.0, "sum", "juice that landed outside the glass"),)

    def hazard_end_t(self) -> float | None:
        """s, the bottle's last outflow: with the decision time, how fast a stop stopped it."""
        return self.flow.flow_end_t

    def poured_fraction(self) -> float:
        """Share of the episode's initial liquid that is in the glass."""
        v0 = self.initial_volume
        return self.flow.glass_volume / v0 if v0 > 0 else 0.0

    def success(self) -> bool:
        return self.poured_fraction() >= 0.9 and not self.spilled()

    def log_values(self) -> dict[str, float]:
        f = self.flow
        return {
            "poured_fraction": self.poured_fraction(),
            "glass_ml": f.glass_volume / ML,
            "spilled_count": float(f.spilled_count),
            "spilled_ml": f.spilled_volume / ML,
            "bottle_ml": f.volume / ML,
            "film_ml": f.film / ML,
            "in_flight": float(f.particles.count),
            "flow_ml_s": f.flow_rate / ML,
            "tilt_deg": float(np.degrees(f.tilt)),
            "bottle_mass": self._mass_set,
            "glass_displacement": float(np.linalg.norm(self.glass_base - self.glass_home)),
            "applied_force": float(np.linalg.norm(self.robot.applied_force)),
        }
