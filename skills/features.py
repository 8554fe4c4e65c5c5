"""Low-level features handed to the monitor every tick, from the robot protocol only.

Feature groups (SI units):

* ``pos_rel`` (3,): TCP position in the skill's feature frame (e.g. the glass), m.
* ``rot_rel`` (3,): rotation vector (rad) of the TCP orientation in the feature frame,
  relative to the skill's reference orientation ``q_ref`` (its first keyframe):
  ``2 log(q_ref^-1 q_rel)``. Measured from the reference, the angles stay far from pi, where
  a rotation vector would flip.
* ``force`` (3,): external force on the tool, base frame, N.
* ``torque`` (3,): external torque on the tool, base frame, Nm.
* ``force_change`` (3,): ``force`` minus its value when the skill began (progress 0), N; a
  resumed skill keeps the start of the try it resumes. What a held object has lost or gained
  since the skill began: a bottle that pours gets lighter, an empty one does not, whatever it
  weighed at the start.
* ``held_weight`` (1,): minus the base-z component of ``force_change``'s reference, N: what the
  tool held weighed when the skill began (constant over a try). A half-full bottle and an
  empty one differ in it from the first tick, whatever they lose later.
* ``progress`` (1,): skill progress in [0, 1].
* ``arm_force`` (3,): the same external force as ``force``, estimated from the arm's joint
  torques instead of the wrist sensor, base frame, N; only from a robot that offers
  ``arm_force()`` (a Panda's ``O_F_ext_hat_K``; the simulated arm: :mod:`robots.torque_estimate`).
  No expert judges it: the monitor's sensor checks compare it with ``force`` to tell a wrist
  whose bias drifts from a force that changes (:mod:`detectors.sensor_health`).
"""

from __future__ import annotations

import numpy as np

from skills.quaternion import pose_in_frame, quat_conjugate, quat_multiply, quat_to_rotvec
from skills.robot import Robot

FEATURE_SIZES = {
    "pos_rel": 3,
    "rot_rel": 3,
    "force": 3,
    "torque": 3,
    "force_change": 3,
    "held_weight": 1,
    "progress": 1,
    "arm_force": 3,
}

# What a client must hand the monitor per group: (unit, frame, meaning). "object" stands for
# the skill's feature frame (its ``feature_object``, else its ``object``), named per skill in
# the model directory's monitor.json.
FEATURE_DOCS = {
    "pos_rel": ("m", "object", "TCP position in the skill's feature frame"),
    "rot_rel": (
        "rad",
        "object",
        "rotation vector 2 log(q_ref^-1 q_rel) of the TCP orientation in the feature frame, "
        "from the skill's reference orientation q_ref (its first keyframe)",
    ),
    "force": ("N", "base", "external force on the tool (wrist F/T sensor, low-passed)"),
    "torque": ("Nm", "base", "external torque on the tool"),
    "force_change": (
        "N",
        "base",
        "force minus its value when the skill began (progress 0; a resumed skill keeps the "
        "start of the try it resumes)",
    ),
    "held_weight": (
        "N",
        "base",
        "minus the z force when the skill began (force_change's reference): the held "
        "object's weight then, constant over a try",
    ),
    "progress": ("1", "-", "skill progress in [0, 1], monotone"),
    "arm_force": (
        "N",
        "base",
        "external force on the tool estimated from the arm's joint torques (optional: only "
        "the sensor checks read it)",
    ),
}

# The groups whose expected values depend on where the tool is and how it is turned: the pose
# itself, and the torque, in which a held object's weight acts with a lever arm that turns with
# the tool. The force (base frame) at rest is the held object's weight and whatever else acts
# on the tool, wherever it is held. While the arm holds a pose off the skill's course by design
# (a resumed skill's wait at its retreat pose) the executor marks these groups off the course
# (``Observation.off_course``), and the monitor does not judge them against the course.
POSE_DEPENDENT_GROUPS = ("pos_rel", "rot_rel", "torque")


def compute_features(
    robot: Robot,
    frame: str,
    reference_orientation: np.ndarray,
    progress: float,
    force_at_start: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """All feature groups at this instant (see the module docstring).

    ``force_at_start``: the force when the skill began (N, base frame), ``force_change``'s
    reference; None on the skill's first tick, which is the reference (``force_change`` 0 N):
    the caller keeps this tick's ``force`` for the ticks after."""
    p, q = robot.tcp_pose()
    p_obj, q_obj = robot.object_pose(frame)
    p_rel, q_rel = pose_in_frame(p, q, p_obj, q_obj)
    rot_rel = quat_to_rotvec(quat_multiply(quat_conjugate(reference_orientation), q_rel))
    wrench = robot.wrench()
    features = {
        "pos_rel": p_rel,
        "rot_rel": rot_rel,
        "force": wrench[:3].copy(),
        "torque": wrench[3:].copy(),
        "progress": np.array((progress,)),
    }
    start = wrench[:3].copy() if force_at_start is None else np.array(force_at_start, dtype=float)
    features["force_change"] = wrench[:3] - start
    features["held_weight"] = -start[2:3]
    estimate = getattr(robot, "arm_force", None)  # an optional second reading of the force
    if estimate is not None:
        features["arm_force"] = np.asarray(estimate(), dtype=float)
    return features
