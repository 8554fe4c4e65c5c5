"""The Franka Panda in torque mode: joint state, dynamics queries and limited torque commands."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pybullet as pb
import pybullet_data

from robots.config import RobotConfig
from robots.visual_model import camera_urdf

ARM_DOF = 7
ASSETS = Path(__file__).resolve().parent / "assets"


def resolve_urdf(path: str) -> str:
    """The absolute path of a URDF given absolute, or under ``robots/assets``, or under
    ``pybullet_data``; the path itself if none has it (``loadURDF`` then says so)."""
    if os.path.isabs(path):
        return path
    for root in (ASSETS, Path(pybullet_data.getDataPath())):
        if (root / path).exists():
            return str(root / path)
    return path


def loadable_urdf(config: RobotConfig) -> str:
    """The file to load for ``config``: its URDF, drawn with the decimated meshes unless
    ``config.visual`` is ``full`` (:mod:`robots.visual_model`)."""
    path = resolve_urdf(config.urdf)
    if config.visual == "decimated" and os.path.isabs(path):
        return camera_urdf(path)
    return path


class Panda:
    """A fixed-base Panda whose arm joints take torques and whose fingers hold a width.

    Facts of ``franka_panda/panda.urdf``: 12 joints, 9 DoF (arm 0-6, fingers 9-10), joint 8
    is the fixed hand joint (the wrist F/T sensor sits there), link 11 ``panda_grasptarget`` is
    the TCP. PyBullet's dynamics queries need the values of all 9 DoF.

    Args:
        client: PyBullet client id.
        config: URDF, initial posture and actuator limits.
    """

    def __init__(self, client: int, config: RobotConfig | None = None):
        self.client = client
        self.config = config or RobotConfig()
        tcp_link_name, sensor_joint_name = self.config.tcp_link, self.config.sensor_joint
        self.body_id = pb.loadURDF(
            loadable_urdf(self.config),
            self.config.base_position,
            useFixedBase=True,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        names = {}
        self.dof_joints: list[int] = []
        for j in range(pb.getNumJoints(self.body_id, physicsClientId=client)):
            info = pb.getJointInfo(self.body_id, j, physicsClientId=client)
            names[info[1].decode()] = j
            names[info[12].decode()] = j  # link j has the same index as its parent joint
            if info[2] != pb.JOINT_FIXED:
                self.dof_joints.append(j)
        self.arm_joints = self.dof_joints[:ARM_DOF]
        unknown = set(self.config.passive_joints) - set(names)
        if unknown:
            raise ValueError(f"{self.config.urdf} has no passive joint(s) {sorted(unknown)}")
        passive = {names[n] for n in self.config.passive_joints}
        self.passive_joints = [j for j in self.dof_joints[ARM_DOF:] if j in passive]
        self.finger_joints = [j for j in self.dof_joints[ARM_DOF:] if j not in passive]
        try:
            self.tcp_link = names[tcp_link_name]
            self.sensor_joint = names[sensor_joint_name]
        except KeyError as err:
            raise ValueError(f"{self.config.urdf} has no link or joint {err}") from None
        self.torque_limits = np.asarray(self.config.torque_limits, dtype=float)
        self.max_torque_step = 0.0  # set by set_control_period
        self._torque_limit_list = self.torque_limits.tolist()
        self._last_torque = [0.0] * ARM_DOF  # floats: the torque limiter's state
        self.resets = 0  # how often the arm was teleported: cached readings of it are stale
        self._zeros = [0.0] * len(self.dof_joints)
        for link in range(-1, pb.getNumJoints(self.body_id, physicsClientId=client)):
            # PyBullet's default 0.04 velocity damping would be a force nobody compensates.
            pb.changeDynamics(
                self.body_id, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=client
            )
        self.reset(np.asarray(self.config.initial_q))

    def set_control_period(self, dt: float) -> None:
        """Torque-rate limit per command: ``torque_rate_limit * dt`` Nm."""
        self.max_torque_step = self.config.torque_rate_limit * dt

    def reset(self, q: np.ndarray) -> None:
        """Teleport the arm to ``q`` (7,) at rest, fingers at the configured width, passive
        joints at 0 with their motors off."""
        c = self.client
        self.resets += 1
        half_width = self.config.finger_width / 2.0
        for j, qj in zip(self.arm_joints, q, strict=True):
            pb.resetJointState(self.body_id, j, float(qj), 0.0, physicsClientId=c)
        for j in self.finger_joints:
            pb.resetJointState(self.body_id, j, half_width, 0.0, physicsClientId=c)
        # Disable the default velocity motors so the arm is torque controlled.
        pb.setJointMotorControlArray(
            self.body_id,
            self.arm_joints,
            pb.VELOCITY_CONTROL,
            forces=[0.0] * ARM_DOF,
            physicsClientId=c,
        )
        for j in self.passive_joints:
            pb.resetJointState(self.body_id, j, 0.0, 0.0, physicsClientId=c)
        if self.passive_joints:
            # Passive joints: no motor at all; the task world applies their forces.
            pb.setJointMotorControlArray(
                self.body_id,
                self.passive_joints,
                pb.VELOCITY_CONTROL,
                forces=[0.0] * len(self.passive_joints),
                physicsClientId=c,
            )
        if self.finger_joints:
            pb.setJointMotorControlArray(
                self.body_id,
                self.finger_joints,
                pb.POSITION_CONTROL,
                targetPositions=[half_width] * len(self.finger_joints),
                forces=[40.0] * len(self.finger_joints),
                physicsClientId=c,
            )
        # Start the torque-rate limiter from gravity compensation, not from zero torque.
        q_all, dq_all = self.joint_state_lists()
        self._last_torque = self.bias_torque_list(q_all, dq_all)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of all DoF (arm first, then fingers), rad and rad/s."""
        q, dq = self.joint_state_lists()
        return np.array(q), np.array(dq)

    def joint_state_lists(self) -> tuple[list[float], list[float]]:
        """:meth:`joint_state` as lists of floats, what the controller and PyBullet take."""
        states = pb.getJointStates(self.body_id, self.dof_joints, physicsClientId=self.client)
        # each state is (position, velocity, reaction wrench, motor torque)
        return [s[0] for s in states], [s[1] for s in states]

    def jacobian(self, q_all: np.ndarray | list[float]) -> np.ndarray:
        """Geometric TCP Jacobian (6, 7) in the base frame: [v; w] = J dq_arm."""
        lin, ang = pb.calculateJacobian(
            self.body_id,
            self.tcp_link,
            (0.0, 0.0, 0.0),
            _floats(q_all),
            self._zeros,
            self._zeros,
            physicsClientId=self.client,
        )
        # A (6, 9) array's first 7 columns: the controller's matrix products see this layout.
        return np.array(lin + ang, dtype=float)[:, :ARM_DOF]

    def bias_torques(self, q_all: np.ndarray, dq_all: np.ndarray) -> np.ndarray:
        """Gravity plus Coriolis/centrifugal torques g(q) + C(q, dq) dq of the arm (7,), Nm."""
        return np.asarray(self.bias_torque_list(q_all, dq_all))

    def bias_torque_list(
        self, q_all: np.ndarray | list[float], dq_all: np.ndarray | list[float]
    ) -> list[float]:
        """:meth:`bias_torques` as a list of 7 floats."""
        tau = pb.calculateInverseDynamics(
            self.body_id,
            _floats(q_all),
            _floats(dq_all),
            self._zeros,
            physicsClientId=self.client,
        )
        return list(tau[:ARM_DOF])

    def mass_matrix(self, q_all: np.ndarray | list[float]) -> np.ndarray:
        """Joint-space inertia of the arm (7, 7), kg m^2."""
        m = pb.calculateMassMatrix(self.body_id, _floats(q_all), physicsClientId=self.client)
        return np.array(m, dtype=float)[:ARM_DOF, :ARM_DOF]

    def tcp_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """TCP position (m), quaternion xyzw, linear (m/s) and angular (rad/s) velocity."""
        s = self._tcp_link_state()
        # One array, four views: a numpy conversion costs more than the query's tuple work.
        state = np.array(s[4] + s[5] + s[6] + s[7])
        return state[:3], state[3:7], state[7:10], state[10:]

    def tcp_state_floats(self) -> tuple[tuple[float, ...], tuple[float, ...], list[float]]:
        """:meth:`tcp_state` as PyBullet gives it: position, quaternion and twist [v; w] as
        floats, for the controller (no arrays to make and take apart again)."""
        s = self._tcp_link_state()
        return s[4], s[5], [*s[6], *s[7]]

    def _tcp_link_state(self) -> tuple:
        """PyBullet's link state of the TCP with its velocity (world position at index 4,
        orientation 5, linear velocity 6, angular velocity 7)."""
        return pb.getLinkState(
            self.body_id,
            self.tcp_link,
            computeLinkVelocity=1,
            computeForwardKinematics=1,
            physicsClientId=self.client,
        )

    def apply_torque(self, tau: np.ndarray | list[float]) -> np.ndarray:
        """Send arm torques after the torque and torque-rate limits; returns what was sent."""
        return np.array(self.apply_torque_list(_floats(tau)))

    def apply_torque_list(self, tau: list[float]) -> list[float]:
        """:meth:`apply_torque` on a list of 7 floats; returns the list sent."""
        # Element by element on floats: numpy calls cost several times more on 7-vectors.
        if self.max_torque_step > 0.0:
            d = self.max_torque_step
            tau = [
                _clip(t, last - d, last + d) for t, last in zip(tau, self._last_torque, strict=True)
            ]
        tau = [
            _clip(t, -limit, limit) for t, limit in zip(tau, self._torque_limit_list, strict=True)
        ]
        pb.setJointMotorControlArray(
            self.body_id,
            self.arm_joints,
            pb.TORQUE_CONTROL,
            forces=tau,
            physicsClientId=self.client,
        )
        self._last_torque = tau
        return tau

    @property
    def last_torque(self) -> np.ndarray:
        """The arm torques (7,) Nm sent last, after the limits."""
        return np.array(self._last_torque)

    def hold_torque(self) -> None:
        """Re-send the last torques: PyBullet forgets torque commands after each physics step."""
        pb.setJointMotorControlArray(
            self.body_id,
            self.arm_joints,
            pb.TORQUE_CONTROL,
            forces=self._last_torque,
            physicsClientId=self.client,
        )


def _floats(values) -> list[float] | tuple[float, ...]:
    """``values`` as Python floats: a list or tuple passes through, an array becomes a list."""
    if type(values) is list or type(values) is tuple:
        return values
    return np.asarray(values, dtype=float).tolist()


def _clip(t: float, low: float, high: float) -> float:
    """``np.minimum(np.maximum(t, low), high)`` on floats, NaNs and signed zeros included:
    ``np.maximum(a, b)`` is ``a if a > b or a != a else b`` (NaN if either is, ``b`` on a tie
    such as -0.0 against 0.0), ``np.minimum`` alike with ``<``."""
    t = t if t > low or t != t else low
    return t if t < high or t != t else high
