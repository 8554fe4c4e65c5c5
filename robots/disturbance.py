"""External forces on the arm over a time window: a person pushing or pulling the robot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb


@dataclass(frozen=True)
class ExternalForce:
    """A constant force (N, base frame) on a link's origin during ``[start, start + duration)`` s.

    The force ramps up and down over ``ramp`` seconds, as a hand's push would.
    """

    start: float
    duration: float
    force: tuple[float, float, float]
    ramp: float = 0.05

    def magnitude_at(self, t: float) -> float:
        """Scale in [0, 1] of the force at time ``t``."""
        if t < self.start or t >= self.start + self.duration:
            return 0.0
        if self.ramp <= 0.0:
            return 1.0
        rise = (t - self.start) / self.ramp
        fall = (self.start + self.duration - t) / self.ramp
        return float(min(1.0, rise, fall))

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


def apply_forces(
    client: int, body: int, link: int, forces: list[ExternalForce], t: float
) -> np.ndarray:
    """Apply the sum of the active forces for one physics step; returns it (3,) in N.

    PyBullet clears external forces after every ``stepSimulation``, so this runs every step.
    """
    total = np.zeros(3)
    for f in forces:
        total += f.magnitude_at(t) * np.asarray(f.force)
    if np.any(total):
        pos = pb.getLinkState(body, link, computeForwardKinematics=1, physicsClientId=client)[4]
        pb.applyExternalForce(
            body, link, total.tolist(), pos, pb.WORLD_FRAME, physicsClientId=client
        )
    return total
