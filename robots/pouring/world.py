"""The pouring world: a Panda holding a bottle of juice by its neck above a glass on the table.

Grasp: the hand is horizontal and points back towards the robot (TCP z = -x of the base) with
the bottle's axis along TCP x; tilting about the hand axis (the Panda's last joint) pours. The
pour frame ``pour_target`` has the glass frame's orientation; in it, tilt ``phi`` is a rotation
about -x, turning the spout towards +y. Liquid: see :mod:`robots.pouring.liquid`.

Object names for ``robot.object_pose``: ``glass`` (true glass base centre), ``pour_target``
(the frame the robot plans its pour in: the glass pose, offset by ``overshoot``), ``bottle``
(the grasp point on the bottle's axis, z along the axis towards the spout).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pybullet as pb

from robots.config import RobotConfig, sample
from robots.disturbance import ExternalForce
from robots.pouring.config import (
    Dripping,
    EmptyBottle,
    GlassMoved,
    Overshoot,
    Perturbation,
    PouringConfig,
)
from robots.pouring.liquid import BottleGeometry, BottleLiquid, GlassGeometry, Particles
from robots.pouring.scene import LiquidVisuals, create_bottle, create_glass
from robots.task_world import TaskWorld
from robots.world import weld_to_link

# TCP orientation holding the bottle upright: TCP x = up (bottle axis), y = +y, z = -x.
UPRIGHT_QUAT = np.array((0.0, -np.sqrt(0.5), 0.0, np.sqrt(0.5)))
BOTTLE_IN_TCP_QUAT = pb.getQuaternionFromEuler((0.0, np.pi / 2.0, 0.0))  # bottle z = TCP x
# IK seed: elbow up, hand turned back; the solution becomes the null-space posture.
START_REST_Q = (0.0, 0.6, 0.0, -1.5, 0.0, 0.6, -1.5)
PANDA_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
PANDA_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
ML = 1e-6  # m^3 per ml


def _jitter(rgb: tuple[float, ...], amount: float, rng: np.random.Generator) -> tuple:
    c = np.clip(np.asarray(rgb) + rng.uniform(-amount, amount, 3), 0.0, 1.0)
    return (*c.tolist(), 1.0)


class PlannedPush(NamedTuple):
    """One push of the ``perturbation`` anomaly, drawn at set-up."""

    progress: float  # of the skill, when it starts
    force: float  # N
    duration: float  # s
    yaw: float  # rad, base frame
    rise_time: float  # s


def _min_jerk(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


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
        self._liquid_rng = np.random.default_rng(rng.integers(2**63))
        self.glass_home = np.array((*(np.asarray(cfg.glass_position) + offset), self.table_z))
        self.glass_base = self.glass_home.copy()

        self.initial_ml = fill * self.liquid.capacity / ML
        self._setup_anomaly(rng)
        self.volume = self.initial_ml * ML  # m^3 in the bottle
        self.initial_volume = self.volume

        self._reset_arm()
        self.glass_id = create_glass(c, self.glass_geometry, self.glass_home, glass_rgba, friction)
        self.grasp_height = self.bottle_geometry.lip_height - cfg.grasp_below_lip
        self.bottle_id = create_bottle(
            c, self.bottle_geometry, self.grasp_height, self._bottle_mass(), bottle_rgba, friction
        )
        self._attach_bottle()
        target = self.glass_home + self._target_offset
        self.target_id = pb.createMultiBody(0.0, -1, -1, target.tolist(), physicsClientId=c)
        self.robot.objects.update(
            {"glass": self.glass_id, "pour_target": self.target_id, "bottle": self.bottle_id}
        )
        self.visuals = LiquidVisuals(
            c, self.glass_geometry, juice, cfg.stream_markers, cfg.puddle_markers, self.table_z
        )
        # Liquid state.
        self.particles = Particles(radius=cfg.particle_radius)
        self.particle_volume = cfg.particle_volume_ml * ML
        self.glass_volume = 0.0
        self.film = 0.0  # m^3 clinging outside the bottle (dripping)
        self._stream_acc = 0.0
        self._drip_acc = 0.0
        self.poured_volume = 0.0
        self.spilled_count = 0
        self.spilled_volume = 0.0
        self.spill_points: list[np.ndarray] = []
        self.first_spill_time: float | None = None
        self.flow_rate = 0.0
        self.flow_end_t: float | None = None  # s, last liquid step with outflow
        self.tilt = 0.0
        self._mass_set = self._bottle_mass()
        self._liquid_every = max(1, round(self.world.rates.physics_hz / cfg.liquid_hz))
        self._liquid_dt = self._liquid_every / self.world.rates.physics_hz
        self._steps = 0
        self.skill, self.progress = "", 0.0
        self.robot.add_render_hook(self.before_render)

    def _reset_arm(self) -> None:
        """Put the arm at the start pose (bottle upright) by IK; it is the null-space posture."""
        panda = self.robot.panda
        c, body = self.world.client, panda.body_id
        target = list(self.config.start_position)
        lower = [*PANDA_LOWER, 0.0, 0.0]
        upper = [*PANDA_UPPER, 0.04, 0.04]
        ranges = [u - lo for u, lo in zip(upper, lower, strict=True)]
        rest = [*START_REST_Q, 0.013, 0.013]
        panda.reset(np.asarray(START_REST_Q))
        q = START_REST_Q
        for _ in range(10):
            q = pb.calculateInverseKinematics(
                body,
                panda.tcp_link,
                target,
                UPRIGHT_QUAT.tolist(),
                lowerLimits=lower,
                upperLimits=upper,
                jointRanges=ranges,
                restPoses=rest,
                maxNumIterations=200,
                residualThreshold=1e-8,
                physicsClientId=c,
            )
            panda.reset(np.asarray(q[:7]))
        q_start = np.clip(np.asarray(q[:7]), PANDA_LOWER, PANDA_UPPER)
        panda.reset(q_start)
        self.robot.controller.q_posture = q_start.copy()
        half = self.config.bottle_neck_radius
        for j in panda.finger_joints:
            pb.resetJointState(body, j, half, 0.0, physicsClientId=c)
        pb.setJointMotorControlArray(
            body,
            panda.finger_joints,
            pb.POSITION_CONTROL,
            targetPositions=[half] * len(panda.finger_joints),
            forces=[40.0] * len(panda.finger_joints),
            physicsClientId=c,
        )

    def _attach_bottle(self) -> None:
        """Fix the bottle to the TCP link (collisions with the arm and hand filtered)."""
        c, panda = self.world.client, self.robot.panda
        tcp_pos, tcp_quat = self.robot.tcp_pose()
        pos, quat = pb.multiplyTransforms(tcp_pos, tcp_quat, (0, 0, 0), BOTTLE_IN_TCP_QUAT)
        pb.resetBasePositionAndOrientation(self.bottle_id, pos, quat, physicsClientId=c)
        # The bottle collides with nothing: its contact pairs cost ~40 us a physics step
        # (a third of the step) and the reference motion keeps it clear of the glass.
        pb.setCollisionFilterGroupMask(self.bottle_id, -1, 0, 0, physicsClientId=c)
        cid = weld_to_link(c, panda.body_id, panda.tcp_link, self.bottle_id, 2000.0)
        self.constraint_id = cid

    def _setup_anomaly(self, rng: np.random.Generator) -> None:
        a = self.anomaly
        self._target_offset = np.zeros(3)
        self.pushes: list[PlannedPush] = []
        self._pushes_started = 0
        self.push_start_time: float | None = None
        self.drip_start: float | None = None
        self.drip_fraction = self.drip_tau = 0.0
        self.dripping = False
        self.move: tuple[float, float, float, float] | None = None  # progress, m, yaw, s
        self.move_start_time: float | None = None
        self.move_blocked_t: float | None = None  # s, when a slide met the robot and stopped
        if isinstance(a, Overshoot):
            d, yaw = sample(a.distance, rng), np.radians(sample(a.direction_deg, rng))
            self._target_offset = np.array((d * np.cos(yaw), d * np.sin(yaw), 0.0))
        elif isinstance(a, Dripping):
            self.drip_start = sample(a.start_progress, rng)
            self.drip_fraction = sample(a.fraction, rng)
            self.drip_tau = sample(a.drain_time, rng)
        elif isinstance(a, Perturbation):
            p = sample(a.progress, rng)
            for _ in range(a.pushes):
                self.pushes.append(
                    PlannedPush(
                        p,
                        sample(a.force, rng),
                        sample(a.duration, rng),
                        np.radians(sample(a.direction_deg, rng)),
                        sample(a.rise_time, rng),
                    )
                )
                p += sample(a.gap, rng)
        elif isinstance(a, EmptyBottle):
            self.initial_ml = min(sample(a.residual_ml, rng), self.initial_ml)
        elif isinstance(a, GlassMoved):
            self.move = (
                sample(a.progress, rng),
                sample(a.distance, rng),
                np.radians(sample(a.direction_deg, rng)),
                sample(a.duration, rng),
            )

    # --- per step / tick ------------------------------------------------------------------
    def _bottle_mass(self) -> float:
        volume = getattr(self, "volume", 0.0)
        held = volume + getattr(self, "film", 0.0) + getattr(self, "_stream_acc", 0.0)
        held += getattr(self, "_drip_acc", 0.0)
        return self.config.bottle_mass + self.config.liquid_density * held

    def on_tick(self, skill: str, progress: float) -> None:
        self.skill, self.progress = skill, progress
        a, t = self.anomaly, self.time
        if isinstance(a, Perturbation) and skill == a.skill:
            while self._pushes_started < len(self.pushes):
                push = self.pushes[self._pushes_started]
                if progress < push.progress:
                    break
                f = (push.force * np.cos(push.yaw), push.force * np.sin(push.yaw), 0.0)
                self.robot.disturbances.append(
                    ExternalForce(t, push.duration, f, ramp=push.rise_time)
                )
                self.push_start_time = self.push_start_time if self._pushes_started else t
                self._pushes_started += 1
        elif isinstance(a, Dripping) and skill == a.skill and progress >= self.drip_start:
            self.dripping = True
        elif (
            isinstance(a, GlassMoved)
            and skill == a.skill
            and self.move_start_time is None
            and progress >= self.move[0]
        ):
            self.move_start_time = t

    def after_physics_step(self, t: float) -> None:
        self._steps += 1
        if self._steps % self._liquid_every:
            return
        self._move_glass(t)
        self._liquid_step(self._liquid_dt, t)

    MOVE_BLOCK_DEPTH = 0.002  # m: how far the sliding glass may cut into the robot

    def _move_glass(self, t: float) -> None:
        if self.move_start_time is None or t < self.move_start_time:
            return
        if self.move_blocked_t is not None:  # stopped at the robot: stays there
            return
        _, dist, yaw, duration = self.move
        s = _min_jerk((t - self.move_start_time) / duration)
        base = self.glass_home + s * dist * np.array((np.cos(yaw), np.sin(yaw), 0.0))
        if np.any(base != self.glass_base):
            c = self.world.client
            pb.resetBasePositionAndOrientation(
                self.glass_id, base.tolist(), (0, 0, 0, 1), physicsClientId=c
            )
            # The glass is teleported (a static body): left to the solver, a glass moved into
            # the hand would shove the arm with kilonewtons. Stop the slide where it would cut
            # into the robot (grazing it does not stop the slide).
            if self._penetration(self.robot.panda.body_id) > self.MOVE_BLOCK_DEPTH:
                pb.resetBasePositionAndOrientation(
                    self.glass_id, self.glass_base.tolist(), (0, 0, 0, 1), physicsClientId=c
                )
                self.move_blocked_t = t
                return
            self.glass_base = base

    def _penetration(self, body: int) -> float:
        """Deepest overlap (m, >= 0) of the glass with ``body`` at their present poses."""
        points = pb.getClosestPoints(self.glass_id, body, 0.0, physicsClientId=self.world.client)
        return max((-p[8] for p in points), default=0.0)

    def _bottle_axis_and_mouth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bottle's grasp point, unit axis (towards the spout) and mouth centre (base, m)."""
        c = self.world.client
        pos, quat = pb.getBasePositionAndOrientation(self.bottle_id, physicsClientId=c)
        pos = np.asarray(pos)
        axis = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 2]
        return pos, axis, pos + axis * self.config.grasp_below_lip

    def _liquid_step(self, dt: float, t: float) -> None:
        c = self.world.client
        pos, axis, lip = self._bottle_axis_and_mouth()
        lin, ang = pb.getBaseVelocity(self.bottle_id, physicsClientId=c)
        lin, ang = np.asarray(lin), np.asarray(ang)
        self.tilt = float(np.arccos(np.clip(axis[2], -1.0, 1.0)))
        down = np.array((0.0, 0.0, -1.0)) + axis[2] * axis  # -up projected on the lip plane
        norm = np.linalg.norm(down)
        down = down / norm if norm > 1e-9 else np.zeros(3)
        q, speed = self.liquid.flow(self.tilt, self.volume) if self.volume > 0 else (0.0, 0.0)
        out = min(q * dt, self.volume)
        self.volume -= out
        self.flow_rate = out / dt
        if out > 0.0:
            self.flow_end_t = t
        if self.dripping:
            self.film += self.drip_fraction * out
            out *= 1.0 - self.drip_fraction
        self._stream_acc += out
        rng = self._liquid_rng
        if self._stream_acc >= self.particle_volume:
            spout = lip + down * self.bottle_geometry.inner_neck_radius
            v_spout = lin + np.cross(ang, spout - pos)
            while self._stream_acc >= self.particle_volume:
                self._stream_acc -= self.particle_volume
                p = spout + axis * 0.002 + rng.uniform(-0.002, 0.002, 3)
                v = v_spout + axis * speed * rng.uniform(0.95, 1.05)
                self.particles.emit(p, v, self.particle_volume)
        if self.film > 0.0:
            drip = self.film * min(1.0, dt / self.drip_tau)
            self.film -= drip
            self._drip_acc += drip
            if self._drip_acc >= self.particle_volume:
                g = self.bottle_geometry
                lip_out = lip + down * g.neck_radius
                bottom = pos - axis * self.grasp_height + down * g.body_radius
                point = lip_out if lip_out[2] < bottom[2] else bottom
                v_point = lin + np.cross(ang, point - pos)
                while self._drip_acc >= self.particle_volume:
                    self._drip_acc -= self.particle_volume
                    p = point + np.array((0.0, 0.0, -0.003)) + rng.uniform(-0.001, 0.001, 3)
                    self.particles.emit(p, v_point.copy(), self.particle_volume)
        landing = self.particles.step(
            dt, self.gravity, self.glass_base, self.glass_geometry, self.table_z
        )
        self.glass_volume += landing.poured_volume
        self.poured_volume += landing.poured_volume
        excess = self.glass_volume - self.glass_geometry.capacity
        if excess > 0.0:  # overflow runs down the outside of the glass
            self.glass_volume -= excess
            self.poured_volume -= excess
            n = max(1, round(excess / self.particle_volume))
            foot = self.glass_base + np.array((self.glass_geometry.outer_radius + 0.01, 0, 0))
            self._record_spill(t, n, excess, np.repeat(foot[None], n, axis=0))
        if landing.spilled_count:
            self._record_spill(
                t, landing.spilled_count, landing.spilled_volume, landing.spill_points
            )
        mass = self._bottle_mass()
        if abs(mass - self._mass_set) > 1e-5:
            pb.changeDynamics(self.bottle_id, -1, mass=mass, physicsClientId=c)
            self._mass_set = mass

    def _record_spill(self, t: float, n: int, volume: float, points: np.ndarray) -> None:
        if self.first_spill_time is None:
            self.first_spill_time = t
        self.spilled_count += n
        self.spilled_volume += volume
        g = self.glass_geometry
        for p in points:
            rel = p[:2] - self.glass_base[:2]
            rho = float(np.hypot(*rel))
            if rho < g.outer_radius + 0.012:  # liquid on the rim or wall runs down to the foot
                rel = rel / max(rho, 1e-9) * (g.outer_radius + 0.012)
            self.spill_points.append(np.array((*(self.glass_base[:2] + rel), self.table_z)))

    def before_render(self) -> None:
        """Write the liquid's visual markers (stream, glass level, puddle) for a camera frame."""
        self.visuals.update(
            self.particles.positions(), self.glass_base, self.glass_volume, self.spill_points
        )

    # --- ground truth, harm, logs ---------------------------------------------------------
    def spilled(self) -> bool:
        return self.spilled_count > 0

    def ground_truth(self) -> bool:
        """Anomalous while the injector's definition holds (see each injector's docstring);
        any spill makes the rest of the episode anomalous, nominal runs included."""
        if self.spilled():
            return True
        a, t = self.anomaly, self.time
        if isinstance(a, EmptyBottle):
            return True
        if isinstance(a, Perturbation):
            return any(f.active(t) for f in self.robot.disturbances)
        if isinstance(a, GlassMoved):
            return self.move_start_time is not None and t >= self.move_start_time
        return False

    # Thresholds of the VLM's action-state labels (what a camera can tell apart).
    LABEL_ABOVE_GLASS = 0.10  # m: TCP within this horizontal distance of the glass axis ...
    LABEL_ABOVE_RIM = 0.10  # m: ... and this high above the rim: "above the glass"
    LABEL_POURED_ML = 100.0  # ml in the glass: juice visibly poured
    LABEL_GLASS_MOVED = 0.02  # m: the glass visibly displaced
    # The pour's precondition, checked once the bottle is tilted this far (nominal pours reach
    # 45 deg about 2 s before the juice flows) ...
    LABEL_AIM_TILT_DEG = 45.0
    # ... the bottle's mouth over the near side of the opening: along the pour direction at
    # most at the glass axis and at least 7 cm before it, at most 4 cm (the inner radius) to
    # the side. The stream leaves the mouth moving forward, so a mouth past the axis throws it
    # onto the far half of the opening or beyond the rim. Nominal pours keep the mouth 2.9-5.1
    # cm before the axis and within 1.5 cm sideways; an overshot pour target puts it 2-5 cm
    # past the axis (DMP executions, tilt 45 deg and more).
    LABEL_AIM_ALONG = (-0.07, 0.0)  # m
    LABEL_AIM_ACROSS = 0.04  # m

    def mouth_offset(self) -> tuple[float, float]:
        """Where the bottle's mouth is over the glass (m): ``(along, across)``.

        ``along``: the mouth centre's horizontal offset from the glass axis along the pour
        direction (the bottle axis projected on the table, positive beyond the axis);
        ``across``: its distance from that line. Both 0 for an upright bottle over the axis.
        """
        _, axis, mouth = self._bottle_axis_and_mouth()
        rel = mouth[:2] - self.glass_base[:2]
        norm = float(np.linalg.norm(axis[:2]))
        if norm < 1e-9:  # upright: no pour direction
            return 0.0, float(np.linalg.norm(rel))
        forward = axis[:2] / norm
        return float(rel @ forward), float(abs(rel[0] * forward[1] - rel[1] * forward[0]))

    def aimed_at_glass(self) -> bool:
        """The pour's precondition: untilted, or the mouth over the near side of the opening."""
        if np.degrees(self.tilt) < self.LABEL_AIM_TILT_DEG:
            return True
        along, across = self.mouth_offset()
        lo, hi = self.LABEL_AIM_ALONG
        return lo <= along <= hi and across <= self.LABEL_AIM_ACROSS

    def vlm_label(self, skill: str, progress: float) -> str:
        """Action state for the VLM's training labels, from simulator state only.

        * ``unsatisfied``: juice was spilled (any particle outside the glass) or the glass was
          pushed more than 2 cm from where it stood: a condition of pouring is violated.
        * ``approach``: ``effect`` once the TCP is within 10 cm (horizontally) of the glass
          axis and more than 10 cm above its rim, else ``pre``. An overshot target leaves
          the bottle beside the glass: still ``pre``.
        * ``pour``: ``unsatisfied`` while the bottle is tilted 45 deg or more and its mouth is
          not over the near side of the glass opening (:meth:`aimed_at_glass`; an overshot
          target or a push puts it elsewhere: the pour's precondition is violated before
          anything spills); else ``effect`` once the glass holds at least 100 ml, else
          ``pre``. An empty bottle never gets to ``effect``.
        """
        displaced = float(np.linalg.norm(self.glass_base - self.glass_home))
        if self.spilled() or displaced > self.LABEL_GLASS_MOVED:
            return "unsatisfied"
        if skill == "approach":
            tcp, _ = self.robot.tcp_pose()
            horizontal = float(np.linalg.norm(tcp[:2] - self.glass_base[:2]))
            rim = self.glass_base[2] + self.glass_geometry.height
            above = horizontal < self.LABEL_ABOVE_GLASS and tcp[2] > rim + self.LABEL_ABOVE_RIM
            return "effect" if above else "pre"
        if not self.aimed_at_glass():
            return "unsatisfied"
        return "effect" if self.glass_volume / ML >= self.LABEL_POURED_ML else "pre"

    def harm(self) -> dict[str, float]:
        return {
            "spilled_particles": float(self.spilled_count),
            "spilled_ml": self.spilled_volume / ML,
            # When the bottle last poured (s): with the reaction time, how fast a stop stopped it.
            **({} if self.flow_end_t is None else {"flow_end_t": self.flow_end_t}),
        }

    def harmed(self) -> bool:
        return self.spilled()

    def poured_fraction(self) -> float:
        """Share of the episode's initial liquid that is in the glass."""
        return self.glass_volume / self.initial_volume if self.initial_volume > 0 else 0.0

    def success(self) -> bool:
        return self.poured_fraction() >= 0.9 and not self.spilled()

    def log_values(self) -> dict[str, float]:
        return {
            "poured_fraction": self.poured_fraction(),
            "glass_ml": self.glass_volume / ML,
            "spilled_count": float(self.spilled_count),
            "spilled_ml": self.spilled_volume / ML,
            "bottle_ml": self.volume / ML,
            "film_ml": self.film / ML,
            "in_flight": float(self.particles.count),
            "flow_ml_s": self.flow_rate / ML,
            "tilt_deg": float(np.degrees(self.tilt)),
            "bottle_mass": self._mass_set,
            "glass_displacement": float(np.linalg.norm(self.glass_base - self.glass_home)),
            "applied_force": float(np.linalg.norm(self.robot.applied_force)),
        }
