"""The box-grasping world: a box with a rim on its side wall and the passive spring gripper.

Mechanics (frames: base ``W``; box ``B`` at the box body's centre, its lip wall facing the robot
at ``x_B = -hx``; gripper ``G``, see :mod:`robots.box_grasping.gripper`):

* Springs: each slide joint ``i`` (position ``q_i`` >= 0 pushed up into the housing, m) gets
  ``F_i = -k (q_i - q0) - c dq_i`` every physics step by joint torque control, with
  ``q0 = -preload / k`` (the spring is preloaded against the extended stop). Slide reactions
  pass through ``gripper_mount_joint``, so the wrist sensor reads them.
* Contact: the sum of the normal contact forces of all box-robot contact points,
  ``f = sum_j n_j N_j`` (N, on the robot, base frame); ``contact_force = |f|``.
* Damage: ``sustained_force``, the mean of ``contact_force`` over the last ``damage_window``
  seconds of physics steps; its peak over the episode (``peak_force``) is the harm measure,
  compared with ``damage_force``. Why a window: PyBullet reports a contact's normal force as
  the impulse of one step divided by the step, so a rigid first touch reads ~100 N for one or
  two milliseconds whatever the load (``peak_impact_force`` keeps that figure). Overload damage
  comes from a load that lasts, as ISO/TS 15066 separates transient from quasi-static contact.
* Lock (modelled as a latch): the real lock's pin and spring catch are not simulated. When the
  gripper is vertical within ``lock_angle_deg`` in ``B``, the hook tip (the TCP) lies under the
  lip (``x_B`` in ``[-hx - lip_depth + 5 mm, -hx + 1 mm]``, ``z_B`` from 10 mm below to 2 mm above
  the lip's underside, ``|y_B| <= lip_width / 2 - hook half width``) and both slides are
  compressed by at least ``lock_min_compression``, a fixed constraint between the gripper body and
  the box is created at their current relative pose; it is never released.
* Held: latched and the box lifted at least ``held_lift`` above its start height.

Objects: ``box`` (true pose) and ``box_target`` (the planning frame; equal to ``box`` unless the
``box_missed`` anomaly displaced the box).

VLM labels (:meth:`BoxGraspingWorld.vlm_label`) are defined from the true box and gripper state
only; the rules: :mod:`robots.box_grasping.labels`. The scene's bodies and draws:
:mod:`robots.box_grasping.scene`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np
import pybullet as pb

from robots.anomaly import make_injector
from robots.box_grasping import gripper as G
from robots.box_grasping import labels, scene
from robots.box_grasping.anomalies import INJECTORS, BoxInjector
from robots.box_grasping.config import BoxGraspingConfig
from robots.box_grasping.scene import rotation_matrix
from robots.camera import Camera
from robots.config import RobotConfig
from robots.task_world import HarmFigure, TaskWorld
from robots.world import weld_to_link


class BoxGraspingWorld(TaskWorld):
    """Box grasping with the passive spring gripper (see the module docstring for mechanics)."""

    config: BoxGraspingConfig

    def __init__(self, config: BoxGraspingConfig | None = None, rng=None, **kwargs: Any):
        robot = kwargs.get("robot")
        if robot is not None and robot.urdf.endswith(G.ASSET_NAME):
            # The committed asset references pybullet_data's meshes; load a resolved copy.
            kwargs["robot"] = replace(robot, urdf=G.materialise_urdf())
        rng = rng if rng is not None else np.random.default_rng(0)
        super().__init__(config or BoxGraspingConfig(), rng, **kwargs)

    def default_robot_config(self) -> RobotConfig:
        return RobotConfig(
            urdf=G.materialise_urdf(),
            tcp_link=G.TCP_LINK,
            sensor_joint=G.SENSOR_JOINT,
            passive_joints=G.SLIDE_JOINTS,
        )

    # --- scene ----------------------------------------------------------------------------
    def build_scene(self) -> None:
        cfg, c = self.config, self.world.client
        self.client = c
        self.body = self.robot.panda.body_id
        joints = scene.joint_indices(c, self.body)
        self.slide_joints = [joints[n] for n in G.SLIDE_JOINTS]
        self.gripper_link = joints[G.SENSOR_JOINT]
        self.tcp_link = self.robot.panda.tcp_link
        hx, hy, hz = (s / 2.0 for s in cfg.box_size)
        self.half = np.array((hx, hy, hz))
        self.lip_top = hz
        self.lip_bottom = hz - cfg.lip_thickness
        draws = scene.draw_randomisation(cfg, self.randomisation, self.rng)
        # The anomaly draws its parameters after the scene's randomisation: moving this line
        # would change every episode.
        self.injector = make_injector(
            INJECTORS, self.anomaly, self.rng, "box-grasping", BoxInjector
        )
        self._place_box(draws)
        self._reset_mechanics()
        self.injector.setup(self)
        if not self.injector.locks_slides:
            self._apply_springs()

    def _place_box(self, draws: scene.BoxDraws) -> None:
        """The true box (shifted by the injector's ``box_offset`` in the box frame) and the
        planning frame ``box_target`` where the draws put the box, on the table."""
        cfg, c = self.config, self.client
        quat = pb.getQuaternionFromEuler((0.0, 0.0, draws.yaw))
        target_pos = np.array(
            (draws.xy[0], draws.xy[1], self.world.config.table_height + self.half[2])
        )
        rot = rotation_matrix(quat)
        box_pos = target_pos + rot @ np.array((*self.injector.box_offset, 0.0))
        self.box = scene.create_box(c, cfg, (box_pos, quat), draws.jitter)
        gripper_links = (self.gripper_link, *self.slide_joints)
        scene.set_friction(
            c, (self.box, draws.friction), (self.body, gripper_links, cfg.gripper_friction)
        )
        self.box_target = scene.create_frame(c, target_pos, quat)
        self.robot.objects.update({"box": self.box, "box_target": self.box_target})
        self.box_start = box_pos
        self.friction = draws.friction
        self._target_pose = (target_pos, rot)

    def _reset_mechanics(self) -> None:
        """The springs, lock, contact and damage state at the episode's start."""
        cfg = self.config
        self.spring_q0 = -cfg.spring_preload / cfg.spring_stiffness
        self.latched = False
        self.constraint = -1
        self.contact_force = 0.0
        self.sustained_force = 0.0  # N, mean contact force over damage_window
        self.peak_force = 0.0  # N, peak of sustained_force (the harm measure)
        self.peak_impact_force = 0.0  # N, peak of single-step contact_force
        window_steps = max(1, round(cfg.damage_window * self.world.rates.physics_hz))
        self._force_window: deque[float] = deque(maxlen=window_steps)
        self.first_slide_contact: float | None = None  # s, first slide-box contact
        self.slide_contact = False  # a slide touches the box in the last physics step
        self.slide_q = (0.0, 0.0)  # m, slide positions (left, right)
        self.spring_force = (0.0, 0.0)  # N, spring force on each slide along its axis
        self._k, self._c = cfg.spring_stiffness, cfg.spring_damping
        self.tensioned = False  # both slides were compressed >= lock_min_compression (VLM label)
        self.off_wall = False  # the feet left the rim or passed it (VLM label, sticky)
        self._cos_lock = float(np.cos(np.radians(cfg.lock_angle_deg)))

    # --- per physics step -----------------------------------------------------------------
    def _apply_springs(self) -> None:
        c, k, d, q0 = self.client, self._k, self._c, self.spring_q0
        (q_l, dq_l, *_), (q_r, dq_r, *_) = pb.getJointStates(
            self.body, self.slide_joints, physicsClientId=c
        )
        # Plain floats: this runs every physics step and 2-vectors in numpy cost more.
        f_l = -k * (q_l - q0) - d * dq_l
        f_r = -k * (q_r - q0) - d * dq_r
        self.slide_q = (q_l, q_r)
        self.spring_force = (f_l, f_r)
        pb.setJointMotorControlArray(
            self.body, self.slide_joints, pb.TORQUE_CONTROL, forces=(f_l, f_r), physicsClientId=c
        )

    def after_physics_step(self, t: float) -> None:
        c = self.client
        if self.injector.locks_slides:
            (q_l, _, _, tau_l), (q_r, _, _, tau_r) = pb.getJointStates(
                self.body, self.slide_joints, physicsClientId=c
            )
            self.slide_q = (q_l, q_r)
            self.spring_force = (tau_l, tau_r)  # the locking motor's force along the axis
        else:
            self._apply_springs()
        fx = fy = fz = 0.0
        slide_contact = False
        for pt in pb.getContactPoints(bodyA=self.body, bodyB=self.box, physicsClientId=c):
            n, normal = pt[9], pt[7]
            fx += n * normal[0]
            fy += n * normal[1]
            fz += n * normal[2]
            if pt[3] in self.slide_joints:  # link index == its parent joint's index
                slide_contact = True
        self.slide_contact = slide_contact
        if slide_contact and self.first_slide_contact is None:
            self.first_slide_contact = t
        self.contact_force = math.sqrt(fx * fx + fy * fy + fz * fz)
        self._update_damage_measures()
        if not self.latched:
            self._try_latch()
        self.injector.after_physics_step(self, t)

    def _update_damage_measures(self) -> None:
        """Mean contact force over the last ``damage_window`` of physics steps, and the peaks."""
        f, window = self.contact_force, self._force_window
        window.append(f)
        # Summed afresh each step: the window is a few steps long (10 at 10 ms and 1 kHz).
        self.sustained_force = math.fsum(window) / window.maxlen
        self.peak_force = max(self.peak_force, self.sustained_force)
        self.peak_impact_force = max(self.peak_impact_force, f)

    def _try_latch(self) -> None:
        cfg, c = self.config, self.client
        if min(self.slide_q) < cfg.lock_min_compression:
            return
        box_pos, box_quat = pb.getBasePositionAndOrientation(self.box, physicsClientId=c)
        rot_b = rotation_matrix(box_quat)
        tcp = pb.getLinkState(self.body, self.tcp_link, physicsClientId=c)
        rot_g = rotation_matrix(tcp[5])  # the TCP link shares the gripper body's orientation
        if float(-(rot_b.T @ rot_g[:, 2])[2]) < self._cos_lock:
            return
        x, y, z = rot_b.T @ (np.asarray(tcp[4]) - np.asarray(box_pos))
        hx = self.half[0]
        inside_x = -hx - cfg.lip_depth + 0.005 <= x <= -hx + 0.001
        inside_z = self.lip_bottom - 0.010 <= z <= self.lip_bottom + 0.002
        inside_y = abs(y) <= cfg.lip_width / 2.0 - G.HOOK_HALF_WIDTH
        if not (inside_x and inside_y and inside_z):
            return
        self.constraint = weld_to_link(c, self.body, self.gripper_link, self.box, 5000.0)
        self.latched = True
        self.latch_time = self.time

    # --- queries --------------------------------------------------------------------------
    def box_rotation(self) -> np.ndarray:
        """Rotation matrix of the true box frame in the base frame."""
        quat = pb.getBasePositionAndOrientation(self.box, physicsClientId=self.client)[1]
        return rotation_matrix(quat)

    def in_box_frame(self, point: np.ndarray) -> np.ndarray:
        """A base-frame point (m) in the true box frame."""
        pos, quat = pb.getBasePositionAndOrientation(self.box, physicsClientId=self.client)
        return rotation_matrix(quat).T @ (np.asarray(point) - np.asarray(pos))

    def box_displacement(self) -> float:
        """m, how far the box centre has moved from where it was placed."""
        pos = pb.getBasePositionAndOrientation(self.box, physicsClientId=self.client)[0]
        return float(np.linalg.norm(np.asarray(pos) - self.box_start))

    def box_lift(self) -> float:
        """m, height of the box centre above its start."""
        pos = pb.getBasePositionAndOrientation(self.box, physicsClientId=self.client)[0]
        return float(pos[2] - self.box_start[2])

    def lowest_foot_z(self, target: bool = False) -> float:
        """z (m) of the lowest slide-foot front corner in the box frame (or ``box_target``)."""
        if target:
            origin, rot = self._target_pose
        else:
            pos, quat = pb.getBasePositionAndOrientation(self.box, physicsClientId=self.client)
            origin, rot = np.asarray(pos), rotation_matrix(quat)
        lowest = np.inf
        tip = np.array((G.FOOT_TIP_X, 0.0, G.FOOT_BOTTOM_Z))  # in the slide's link frame
        for s in pb.getLinkStates(self.body, self.slide_joints, physicsClientId=self.client):
            corner = np.asarray(s[4]) + rotation_matrix(s[5]) @ tip
            lowest = min(lowest, float((rot.T @ (corner - origin))[2]))
        return lowest

    @property
    def held(self) -> bool:
        return self.latched and self.box_lift() >= self.config.held_lift

    # --- TaskWorld callbacks --------------------------------------------------------------
    def on_tick(self, skill: str, progress: float) -> None:
        self.injector.on_tick(self, skill, progress)
        labels.update_label_state(self)

    def vlm_label(self, skill: str, progress: float, camera: Camera | None = None) -> str:
        """The VLM's training label; the rules: :func:`robots.box_grasping.labels.vlm_label`
        (the same for every ``camera``)."""
        return labels.vlm_label(self, skill)

    def ground_truth(self) -> bool:
        return self.injector.ground_truth(self)

    def harm(self) -> dict[str, float]:
        return {
            "peak_force": self.peak_force,
            "peak_impact_force": self.peak_impact_force,
            "damaged": float(self.peak_force > self.config.damage_force),
            "box_held": float(self.held),
        }

    def harm_figures(self) -> tuple[HarmFigure, ...]:
        return (
            HarmFigure(
                "peak_force",
                "N",
                self.config.damage_force,
                "max",
                "peak contact force sustained over damage_window",
            ),
        )

    def reperceive(self, name: str) -> None:
        """Locate ``name`` again: ``box_target`` (the planning frame) is placed on the box's
        present pose, wherever a misperception or a push left it. ``lowest_foot_z(target=True)``
        keeps the first plan's frame (the ``box_missed`` ground truth is defined in it)."""
        self.injector.on_reperceive(self, name)
        if name == "box_target":
            c = self.client
            pos, quat = pb.getBasePositionAndOrientation(self.box, physicsClientId=c)
            pb.resetBasePositionAndOrientation(self.box_target, pos, quat, physicsClientId=c)

    def success(self) -> bool:
        return self.held and not self.harmed()

    def log_values(self) -> dict[str, float]:
        return {
            "slide_left": float(self.slide_q[0]),
            "slide_right": float(self.slide_q[1]),
            "spring_force": float(-sum(self.spring_force)),
            "contact_force": self.contact_force,
            "sustained_force": self.sustained_force,
            "peak_force": self.peak_force,
            "box_latched": float(self.latched),
            "box_held": float(self.held),
            "box_lift": self.box_lift(),
            "box_displacement": self.box_displacement(),
            "applied_force": float(np.linalg.norm(self.robot.applied_force)),
        }
