"""A simulated Panda in a PyBullet world, offered through the ``skills.robot.Robot`` protocol.

One :meth:`PandaSim.step` is one control period: the impedance controller computes torques once,
then the physics runs ``physics_steps_per_control`` steps, applying any external disturbance and
calling the registered per-physics-step hooks (a liquid model, ground-truth bookkeeping).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pybullet as pb

from robots.camera import Camera
from robots.config import CameraConfig, ControllerConfig, RobotConfig, SensorsConfig
from robots.disturbance import ExternalForce, apply_forces
from robots.impedance import CartesianImpedanceController
from robots.panda import Panda
from robots.reflexes import Reflex, ReflexGuard
from robots.torque_estimate import external_force
from robots.world import World
from robots.wrench import WristSensor

StepHook = Callable[[float], None]


class PandaSim:
    """Panda + impedance controller + wrist sensor + camera + disturbances in one world.

    Args:
        world: The physics world (already reset).
        robot: Arm settings.
        controller: Impedance gains.
        sensors: Wrist sensor noise and filter.
        camera: External camera, or None for none.
        rng: The episode's generator (sensor noise).
    """

    def __init__(
        self,
        world: World,
        robot: RobotConfig | None = None,
        controller: ControllerConfig | None = None,
        sensors: SensorsConfig | None = None,
        camera: CameraConfig | None = None,
        rng: np.random.Generator | None = None,
        camera_eye_offset: np.ndarray | None = None,
        camera_target_offset: np.ndarray | None = None,
    ):
        self.world = world
        self.rates = world.rates
        self.panda = Panda(world.client, robot)
        self.panda.set_control_period(self.control_period)
        self.controller = CartesianImpedanceController(
            self.panda, controller or ControllerConfig(), self.control_period
        )
        sensors = sensors or SensorsConfig()
        # The filtered sensor is sampled every few control steps (250 Hz by default): plenty
        # for a tens-of-Hz low-pass, and each reading costs as much as the physics step.
        self._sensor_every = max(1, round(self.rates.control_hz / sensors.rate_hz))
        self.sensor = WristSensor(
            self.panda,
            sensors,
            world.config.gravity,
            self._sensor_every * self.control_period,
            rng,
        )
        self.camera = (
            Camera(
                world.client,
                camera,
                eye_offset=camera_eye_offset,
                target_offset=camera_target_offset,
                scenery=world.scenery,
            )
            if camera
            else None
        )
        self._reflexes = ReflexGuard() if self.panda.config.reflexes else None
        self.objects: dict[str, int] = {}
        self.disturbances: list[ExternalForce] = []
        self.applied_force = np.zeros(3)  # N, the disturbance acting now (ground truth)
        self._hooks: list[StepHook] = []
        self._render_hooks: list[Callable[[], None]] = []
        self._filtered_sensor = sensors.lowpass_hz > 0.0
        self._physics_per_control = self.rates.physics_steps_per_control
        self._control_steps = 0
        self._wrench: np.ndarray | None = None
        self._step_start: tuple[list[float], list[float]] | None = None  # (q, dq) lists
        # TCP state read after the last step's physics (see _tcp_state) and what it is valid for
        self._tcp: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._tcp_valid_for: tuple[int, int] | None = None  # (physics step, arm resets)
        pos, quat = self.tcp_pose()
        self._setpoint = (pos.tolist(), quat.tolist(), [0.0] * 6)

    # --- the Robot protocol -------------------------------------------------------------
    @property
    def control_period(self) -> float:
        return 1.0 / self.rates.control_hz

    def time(self) -> float:
        return self.world.time

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pos, quat, _, _ = self._tcp_state()
        return pos, quat

    def tcp_twist(self) -> np.ndarray:
        _, _, lin, ang = self._tcp_state()
        return np.concatenate((lin, ang))

    def wrench(self) -> np.ndarray:
        if self._wrench is None:
            self._wrench = self.sensor.read()
        return self._wrench.copy()

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        try:
            body = self.objects[name]
        except KeyError:
            raise KeyError(
                f"no object {name!r} in this scene; objects: {sorted(self.objects)}"
            ) from None
        pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=self.world.client)
        return np.asarray(pos), np.asarray(quat)

    def set_gains(self, stiffness: np.ndarray, damping: np.ndarray | None = None) -> None:
        self.controller.set_gains(stiffness, damping)

    def command(
        self, position: np.ndarray, orientation: np.ndarray, twist: np.ndarray | None = None
    ) -> None:
        position = np.asarray(position, float)
        orientation = np.asarray(orientation, float)
        if position.shape != (3,) or orientation.shape != (4,):
            raise ValueError(
                f"setpoint needs position (3,) and quaternion xyzw (4,), got "
                f"{position.shape} and {orientation.shape}"
            )
        x, y, z, w = orientation.tolist()
        norm = math.sqrt(x * x + y * y + z * z + w * w)  # runs every control step: no numpy
        px, py, pz = position.tolist()
        if not math.isfinite(norm) or abs(norm - 1.0) > 1e-3 or not math.isfinite(px + py + pz):
            raise ValueError(f"setpoint must be finite with a unit quaternion, got {orientation}")
        twist = [0.0] * 6 if twist is None else np.asarray(twist, float).tolist()
        # Kept as floats for the controller; x / norm is what orientation / norm computes.
        self._setpoint = ([px, py, pz], [x / norm, y / norm, z / norm, w / norm], twist)

    def _tcp_shareable(self) -> bool:
        """Whether a TCP reading may be shared: no physics step and no arm reset since this
        class's last step (see :meth:`_tcp_state`)."""
        return self._tcp_valid_for == (self.world.step_count, self.panda.resets)

    def _tcp_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``Panda.tcp_state()``, read from PyBullet at most once per physics state.

        Between two steps the executor asks for the TCP pose for its divergence check, for the
        DMP update, and the next step asks again before any physics ran: one ``getLinkState``
        with forward kinematics and velocities instead of up to three. A reading is shared only
        after this class's own physics steps and only until the world steps or the arm is reset
        (``Panda.resets``), so set-up code that teleports the arm never gets a stale state. The
        shared arrays are made read-only: a caller that changed one in place would change
        everybody's.
        """
        if not self._tcp_shareable():
            return self.panda.tcp_state()
        if self._tcp is None:
            self._tcp = self.panda.tcp_state()
            for a in self._tcp:
                a.flags.writeable = False
        return self._tcp

    def _tcp_floats(self) -> tuple:
        """The TCP's position, quaternion and twist as floats: the shared reading if one was
        taken since the last physics step, else straight from PyBullet (the same values)."""
        if self._tcp is not None and self._tcp_shareable():
            pos, quat, lin, ang = self._tcp
            return pos.tolist(), quat.tolist(), lin.tolist() + ang.tolist()
        return self.panda.tcp_state_floats()

    def step(self) -> None:
        panda = self.panda
        q, dq = panda.joint_state_lists()
        self._step_start = (q, dq)  # the joint-torque estimate's start of the period
        if self._reflexes is not None:
            self._reflexes.check(q, dq, self.world.time)
        pos, quat, twist = self._tcp_floats()
        position_d, orientation_d, twist_d = self._setpoint
        # Floats throughout: the controller and PyBullet take them without conversion.
        tau = self.controller.torque_list(
            q, dq, (pos, quat), twist, (position_d, orientation_d), twist_d
        )
        panda.apply_torque_list(tau)
        world = self.world
        for i in range(self._physics_per_control):
            if i > 0:
                panda.hold_torque()  # zero-order hold of the torque over the control period
            if self.disturbances:
                self.applied_force = apply_forces(
                    world.client, panda.body_id, panda.tcp_link, self.disturbances, world.time
                )
            world.step()
            if self._hooks:
                t = world.time
                for hook in self._hooks:
                    hook(t)
        self._control_steps += 1
        self._tcp, self._tcp_valid_for = None, (self.world.step_count, panda.resets)
        if self._filtered_sensor:
            if self._control_steps % self._sensor_every == 0:
                self._wrench = self.sensor.read()
        else:
            self._wrench = None

    def render(self) -> np.ndarray:
        if self.camera is None:
            raise RuntimeError("this scene has no camera; add a camera section to the scenario")
        self.before_frame()
        return self.camera.render()

    # --- beyond the protocol --------------------------------------------------------------
    def arm_force(self) -> np.ndarray:
        """The external force on the tool (3,), N, base frame, estimated from the joint
        torques over the last control period (:mod:`robots.torque_estimate`): the second
        reading of the wrist's force that the monitor's bias check compares it with."""
        now = self.panda.joint_state_lists()
        # The last period's start, unless the arm was moved outside this class's steps since
        # (set-up code, a teleport): then the estimate of the arm at rest in its present state.
        start = self._step_start if self._tcp_shareable() and self._step_start else now
        return external_force(self.panda, start, now[1], self.control_period, self.sensor.tool_mass)

    def reflex(self) -> Reflex | None:
        """The reflex that stopped the arm (a joint past the datasheet's limits at the start
        of a control step, :mod:`robots.reflexes`), or None."""
        return None if self._reflexes is None else self._reflexes.tripped

    def add_step_hook(self, hook: StepHook) -> None:
        """Call ``hook(t)`` after every physics step (t in s)."""
        self._hooks.append(hook)

    def add_render_hook(self, hook: Callable[[], None]) -> None:
        """Call ``hook()`` before every frame (e.g. to move visual-only markers into place)."""
        self._render_hooks.append(hook)

    def before_frame(self) -> None:
        """Run the render hooks: call before any ``getCameraImage`` of this world (the monitor's
        camera, or another, e.g. :mod:`demo.run.presentation`), so visual-only markers are in
        place."""
        for hook in self._render_hooks:
            hook()

    def hold_current_pose(self) -> None:
        """Command the present TCP pose at rest (e.g. after a reset)."""
        pos, quat = self.tcp_pose()
        self.controller.reset()
        self.command(pos, quat)

    @property
    def last_torque(self) -> np.ndarray:
        """Arm torques (7,) Nm sent at the last control step."""
        return self.panda.last_torque
