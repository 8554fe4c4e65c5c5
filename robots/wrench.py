"""Wrist force/torque sensor on the Panda's hand joint.

PyBullet's joint force/torque sensor reports the reaction wrench that the parent link (link 8,
the flange) exerts on the child (the hand), expressed in the hand's link frame, about the hand
frame's origin. We turn it into the *external* wrench acting on the tool, in the base frame:

    f_ext   = -R f_sensor - m_tool g
    tau_ext = -R tau_sensor - r_com x (m_tool g)

with ``R`` the hand frame's rotation, ``g = (0, 0, gravity)``, ``m_tool`` the hand, fingers and
any known payload, and ``r_com`` their centre of mass relative to the hand frame origin (base
frame). In free air at rest both are zero; a 1 kg weight hanging from the tool reads
``f_ext = (0, 0, -9.81) N``. Torques are about the sensor (hand frame) origin. Inertial forces
of the tool while it accelerates are not compensated (they are real signal at < 1 N here).
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from robots.config import SensorsConfig
from robots.panda import Panda


class WristSensor:
    """Compensated, optionally noisy and low-pass filtered wrench at the Panda's wrist.

    Args:
        panda: The arm carrying the sensor.
        config: Noise and filter settings.
        gravity: Gravity along base z, m/s^2.
        sample_period: Seconds between two :meth:`read` calls (for the low-pass filter).
        rng: Generator for the noise (the episode's, for determinism).
    """

    def __init__(
        self,
        panda: Panda,
        config: SensorsConfig,
        gravity: float,
        sample_period: float,
        rng: np.random.Generator | None = None,
    ):
        self.panda = panda
        self.config = config
        self.gravity = np.array((0.0, 0.0, gravity))
        self.rng = rng or np.random.default_rng(0)
        c, body = panda.client, panda.body_id
        pb.enableJointForceTorqueSensor(body, panda.sensor_joint, 1, physicsClientId=c)
        self.hand_link = panda.sensor_joint
        self._tool_links = [
            j for j in range(pb.getNumJoints(body, physicsClientId=c)) if j >= self.hand_link
        ]
        self._tool_mass = sum(
            pb.getDynamicsInfo(body, j, physicsClientId=c)[0] for j in self._tool_links
        )
        self.payload_mass = 0.0
        self.payload_com_hand = np.zeros(3)
        if config.lowpass_hz > 0.0:
            rc = 1.0 / (2.0 * np.pi * config.lowpass_hz)
            self._alpha = sample_period / (rc + sample_period)
        else:
            self._alpha = 1.0
        self._filtered: np.ndarray | None = None

    def set_payload(self, mass: float, com_hand: np.ndarray | None = None) -> None:
        """Declare a known payload (kg; centre of mass in the hand frame, m) to compensate."""
        if mass < 0 or not np.isfinite(mass):
            raise ValueError(f"payload mass must be a finite value >= 0 kg, got {mass}")
        self.payload_mass = float(mass)
        self.payload_com_hand = np.zeros(3) if com_hand is None else np.asarray(com_hand, float)

    def raw_base(self) -> np.ndarray:
        """Uncompensated reaction wrench of the flange on the hand (6,), base frame."""
        c, body = self.panda.client, self.panda.body_id
        reading = np.asarray(pb.getJointState(body, self.hand_link, physicsClientId=c)[2])
        frame = pb.getLinkState(body, self.hand_link, computeForwardKinematics=1, physicsClientId=c)
        rot = np.asarray(pb.getMatrixFromQuaternion(frame[5])).reshape(3, 3)
        return np.concatenate((rot @ reading[:3], rot @ reading[3:]))

    def _tool_com_offset(self) -> tuple[np.ndarray, float]:
        """Centre of mass of hand + fingers + payload relative to the hand origin, base frame."""
        c, body = self.panda.client, self.panda.body_id
        states = pb.getLinkStates(
            body, self._tool_links, computeForwardKinematics=1, physicsClientId=c
        )
        hand_origin = np.asarray(states[0][4])
        rot = np.asarray(pb.getMatrixFromQuaternion(states[0][5])).reshape(3, 3)
        weighted = np.zeros(3)
        for j, s in zip(self._tool_links, states, strict=True):
            m = pb.getDynamicsInfo(body, j, physicsClientId=c)[0]
            weighted += m * (np.asarray(s[0]) - hand_origin)
        weighted += self.payload_mass * (rot @ self.payload_com_hand)
        mass = self._tool_mass + self.payload_mass
        return weighted / max(mass, 1e-12), mass

    def read(self) -> np.ndarray:
        """The external wrench on the tool (6,): force N, torque Nm about the hand origin, base."""
        raw = self.raw_base()
        r_com, mass = self._tool_com_offset()
        weight = mass * self.gravity
        wrench = np.concatenate((-raw[:3] - weight, -raw[3:] - np.cross(r_com, weight)))
        if self.config.force_noise_std > 0.0 or self.config.torque_noise_std > 0.0:
            std = np.repeat((self.config.force_noise_std, self.config.torque_noise_std), 3)
            wrench = wrench + self.rng.normal(0.0, 1.0, 6) * std
        if self._filtered is None or self._alpha >= 1.0:
            self._filtered = wrench
        else:
            self._filtered = self._filtered + self._alpha * (wrench - self._filtered)
        return self._filtered.copy()
