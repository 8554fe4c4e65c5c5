"""The arm's reflexes, as a Panda's controller has them: a joint beyond its limits stops the arm.

A real Panda stops (a "reflex") when a joint's position or velocity crosses the datasheet's
limits; the run is over until an operator recovers the robot. The simulated arm has the
datasheet's torque limits, and its torque rate is limited to the datasheet's 1000 Nm/s before a
command is sent (:class:`robots.panda.Panda`, as libfranka's rate limiter does), so a torque
rate never reaches a reflex; joint positions and velocities can, under a hard push or pull.

:class:`ReflexGuard` checks every control step's joint state against the limits below
(Franka Emika Panda datasheet, joint space, rad and rad/s) and keeps the first crossing
(:class:`Reflex`: which joint, what, by how much). The control loop ends the episode there
(status ``reflex``) and the episode counts as harmed (:mod:`skills.execution.control`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

# Joint position limits (rad), joints 1-7.
PANDA_Q_MIN = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
PANDA_Q_MAX = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
# Joint velocity limits (rad/s), joints 1-7.
PANDA_DQ_MAX = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)


@dataclass(frozen=True)
class Reflex:
    """A joint limit crossed: the arm stopped.

    Attributes:
        joint: The joint, 1-7 (the datasheet's numbering).
        kind: ``position`` or ``velocity``.
        value: The joint's position (rad) or velocity (rad/s) then.
        limit: The limit it crossed, in the same unit.
        t: s of episode time.
    """

    joint: int
    kind: str
    value: float
    limit: float
    t: float

    def describe(self) -> str:
        """One phrase, e.g. ``"joint 4 velocity 2.41 rad/s beyond 2.175"``."""
        unit = "rad/s" if self.kind == "velocity" else "rad"
        return (
            f"joint {self.joint} {self.kind} {self.value:.3g} {unit} beyond {self.limit:g} "
            f"at {self.t:.2f} s"
        )


class ReflexGuard:
    """Checks the arm's joint states against the limits; keeps the first crossing.

    Args:
        q_min, q_max: Position limits (rad) per arm joint.
        dq_max: Velocity limits (rad/s) per arm joint.
    """

    def __init__(
        self,
        q_min: Sequence[float] = PANDA_Q_MIN,
        q_max: Sequence[float] = PANDA_Q_MAX,
        dq_max: Sequence[float] = PANDA_DQ_MAX,
    ) -> None:
        self._limits = tuple(zip(q_min, q_max, dq_max, strict=True))
        self.tripped: Reflex | None = None

    def check(self, q: Sequence[float], dq: Sequence[float], t: float) -> Reflex | None:
        """The reflex if a joint of ``q`` (rad), ``dq`` (rad/s) (the arm's first joints)
        crosses its limit at ``t`` s; the first one is kept (:attr:`tripped`)."""
        if self.tripped is not None:
            return self.tripped
        for j, ((lo, hi, vmax), qj, vj) in enumerate(zip(self._limits, q, dq, strict=False)):
            if qj < lo or qj > hi:
                limit = lo if qj < lo else hi
                self.tripped = Reflex(j + 1, "position", float(qj), limit, float(t))
                break
            if vj > vmax or vj < -vmax:
                self.tripped = Reflex(j + 1, "velocity", float(vj), vmax, float(t))
                break
        return self.tripped
