"""Scripted reference motions: minimum-jerk segments through keyframes in an object frame.

A skill's reference motion (the task YAML's ``keyframes``) is a list of poses relative to the
skill's object frame, each with the time (s, from the skill start) at which it is reached. The
motion starts at the robot's pose when the skill begins. Between keyframes the position follows
a minimum-jerk profile and the orientation turns about a fixed axis with the same profile:

    x(t) = x_a + (x_b - x_a) h(u),   q(t) = exp(h(u) * 2 log(q_b q_a^-1) / 2) q_a,
    h(u) = 10 u^3 - 15 u^4 + 6 u^5,  u = (t - t_a) / (t_b - t_a)

so each segment starts and ends at rest. Demonstrations execute this with human-like timing
and offset variations; DMPs are then learned from what the robot really did.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skills.quaternion import pose_compose, quat_error, quat_from_rotvec, quat_multiply


def quat_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """Quaternion xyzw of fixed-axis roll-pitch-yaw angles (rad): R = Rz(yaw) Ry(pitch) Rx(roll).

    This is PyBullet's ``getQuaternionFromEuler`` convention; it is used only to read
    human-written keyframes, never to compute errors.
    """
    r, p, y = (float(a) / 2.0 for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        (
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        )
    )


@dataclass(frozen=True)
class Waypoint:
    """A pose reached at time ``t`` (s from the skill start), base frame."""

    t: float
    position: np.ndarray
    quaternion: np.ndarray


class ReferenceMotion:
    """Minimum-jerk interpolation through waypoints (base frame).

    Args:
        waypoints: Poses with strictly increasing times; the first is the start (usually t = 0).
    """

    def __init__(self, waypoints: list[Waypoint]):
        if len(waypoints) < 2:
            raise ValueError("a reference motion needs a start and at least one keyframe")
        times = [w.t for w in waypoints]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"keyframe times must increase strictly, got {times}")
        self.waypoints = waypoints
        self.duration = times[-1]

    @classmethod
    def from_keyframes(
        cls,
        start: tuple[np.ndarray, np.ndarray],
        keyframes: list[tuple[float, np.ndarray, np.ndarray]],
        object_pose: tuple[np.ndarray, np.ndarray],
        time_scale: float = 1.0,
        offsets: list[np.ndarray] | None = None,
    ) -> ReferenceMotion:
        """Build from the start pose (base) and keyframes ``(t, position, quat)`` in the object
        frame, with times scaled by ``time_scale`` and optional position offsets (base, m)."""
        points = [Waypoint(0.0, np.asarray(start[0], float), np.asarray(start[1], float))]
        for i, (t, p_obj, q_obj) in enumerate(keyframes):
            p, q = pose_compose(object_pose[0], object_pose[1], p_obj, q_obj)
            if offsets is not None:
                p = p + offsets[i]
            if np.dot(q, points[-1].quaternion) < 0:  # stay on one hemisphere
                q = -q
            points.append(Waypoint(t * time_scale, p, q))
        return cls(points)

    def sample_many(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose and twist at each of ``times`` (s), vectorised: positions (n, 3), quaternions
        (n, 4), twists (n, 6); a minimum-jerk segment between consecutive waypoints, the
        rotation along the geodesic. Sampling step by step would cost more than the physics."""
        pts = self.waypoints
        knots = np.array([w.t for w in pts])
        t = np.clip(np.asarray(times, float), 0.0, self.duration)
        i = np.clip(np.searchsorted(knots, t, side="right"), 1, len(pts) - 1)
        pa = np.array([w.position for w in pts])
        qa = np.array([w.quaternion for w in pts])
        span = knots[i] - knots[i - 1]
        u = np.clip((t - knots[i - 1]) / span, 0.0, 1.0)
        h = 10 * u**3 - 15 * u**4 + 6 * u**5
        dh = (30 * u**2 - 60 * u**3 + 30 * u**4) / span
        rotvec = quat_error(qa[i], qa[i - 1])
        position = pa[i - 1] + (pa[i] - pa[i - 1]) * h[:, None]
        quaternion = quat_multiply(quat_from_rotvec(rotvec * h[:, None]), qa[i - 1])
        twist = np.concatenate(((pa[i] - pa[i - 1]) * dh[:, None], rotvec * dh[:, None]), axis=1)
        end = np.asarray(times) >= self.duration
        position[end], quaternion[end], twist[end] = pa[-1], qa[-1], 0.0
        return position, quaternion, twist
