"""PyBullet set-up of the pouring scene: the glass, the bottle held in the hand, the arm's start
pose, and pools of visual-only markers.

The liquid itself is never a dynamic body (resting spheres cost a torque-controlled loop ~20x):
the stream, the juice in the glass and the puddle are visual shapes whose poses are written only
when the camera renders (:class:`LiquidVisuals`).
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from robots.pouring.liquid import BottleGeometry, GlassGeometry
from robots.sim_robot import PandaSim
from robots.world import weld_to_link

PARKED = (0.0, 0.0, -5.0)  # m, below the floor: where unused markers wait, out of view
GLASS_SEGMENTS = 14  # + 2 bottom plates: createVisualShapeArray crashes beyond 16 shapes
# TCP orientation holding the bottle upright: TCP x = up (bottle axis), y = +y, z = -x.
UPRIGHT_QUAT = np.array((0.0, -np.sqrt(0.5), 0.0, np.sqrt(0.5)))
BOTTLE_IN_TCP_QUAT = pb.getQuaternionFromEuler((0.0, np.pi / 2.0, 0.0))  # bottle z = TCP x
# IK seed: elbow up, hand turned back; the solution becomes the null-space posture.
START_REST_Q = (0.0, 0.6, 0.0, -1.5, 0.0, 0.6, -1.5)
PANDA_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
PANDA_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)


def reset_arm(robot: PandaSim, start_position: tuple[float, float, float], finger: float) -> None:
    """Put the arm at the start pose by IK: TCP at ``start_position`` (m, base frame) holding
    the bottle upright; the solution becomes the null-space posture. Each finger stands
    ``finger`` (m) from the hand's centre line: the neck's radius, closed on it."""
    panda = robot.panda
    c, body = robot.world.client, panda.body_id
    target = list(start_position)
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
    robot.controller.q_posture = q_start.copy()
    for j in panda.finger_joints:
        pb.resetJointState(body, j, finger, 0.0, physicsClientId=c)
    pb.setJointMotorControlArray(
        body,
        panda.finger_joints,
        pb.POSITION_CONTROL,
        targetPositions=[finger] * len(panda.finger_joints),
        forces=[40.0] * len(panda.finger_joints),
        physicsClientId=c,
    )


def attach_bottle(robot: PandaSim, bottle: int) -> int:
    """Fix the bottle to the TCP link, its axis along TCP x; returns the constraint id."""
    c, panda = robot.world.client, robot.panda
    tcp_pos, tcp_quat = robot.tcp_pose()
    pos, quat = pb.multiplyTransforms(tcp_pos, tcp_quat, (0, 0, 0), BOTTLE_IN_TCP_QUAT)
    pb.resetBasePositionAndOrientation(bottle, pos, quat, physicsClientId=c)
    # The bottle collides with nothing: its contact pairs cost ~40 us a physics step
    # (a third of the step) and the reference motion keeps it clear of the glass.
    pb.setCollisionFilterGroupMask(bottle, -1, 0, 0, physicsClientId=c)
    return weld_to_link(c, panda.body_id, panda.tcp_link, bottle, 2000.0)


def create_glass(
    client: int,
    glass: GlassGeometry,
    position: np.ndarray,
    rgba: tuple[float, float, float, float],
    friction: float,
) -> int:
    """A static open-top glass: a ring of box segments on a disc; its frame at the base centre."""
    n = GLASS_SEGMENTS
    r_mid = glass.inner_radius + glass.wall / 2.0
    # Chord of each segment slightly longer than the arc so that the ring has no gaps.
    half_len = r_mid * np.tan(np.pi / n) + glass.wall / 2.0
    wall_h = glass.height - glass.bottom
    shapes, positions, orientations, extents = [], [], [], []
    for k in range(n):
        a = 2.0 * np.pi * k / n
        positions.append((r_mid * np.cos(a), r_mid * np.sin(a), glass.bottom + wall_h / 2.0))
        orientations.append(pb.getQuaternionFromEuler((0.0, 0.0, a)))
        extents.append((glass.wall / 2.0, half_len, wall_h / 2.0))
        shapes.append(pb.GEOM_BOX)
    # The bottom: two squares at 0 and 45 deg make an octagon inside the ring.
    half_side = glass.inner_radius * np.cos(np.pi / 8) + glass.wall / 2.0
    for a in (0.0, np.pi / 4):
        positions.append((0.0, 0.0, glass.bottom / 2.0))
        orientations.append(pb.getQuaternionFromEuler((0.0, 0.0, a)))
        extents.append((half_side, half_side, glass.bottom / 2.0))
        shapes.append(pb.GEOM_BOX)
    col = pb.createCollisionShapeArray(
        shapes,
        halfExtents=extents,
        collisionFramePositions=positions,
        collisionFrameOrientations=orientations,
        physicsClientId=client,
    )
    vis = pb.createVisualShapeArray(
        shapes,
        halfExtents=extents,
        visualFramePositions=positions,
        visualFrameOrientations=orientations,
        rgbaColors=[rgba] * len(shapes),
        physicsClientId=client,
    )
    body = pb.createMultiBody(0.0, col, vis, position.tolist(), physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=client)
    return body


def create_bottle(
    client: int,
    bottle: BottleGeometry,
    grasp_height: float,
    mass: float,
    rgba: tuple[float, float, float, float],
    friction: float,
) -> int:
    """A bottle body whose frame (and lumped centre of mass) is the grasp point on its axis.

    The body and neck cylinders sit at ``-grasp_height`` and above along the frame's z axis, so
    the outside bottom is at ``z = -grasp_height`` and the lip at ``lip_height - grasp_height``.
    """
    z_body = bottle.body_height / 2.0 - grasp_height
    z_neck = bottle.body_height + bottle.neck_height / 2.0 - grasp_height
    kw = {
        "radii": [bottle.body_radius, bottle.neck_radius],
        "lengths": [bottle.body_height, bottle.neck_height],
        "physicsClientId": client,
    }
    col = pb.createCollisionShapeArray(
        [pb.GEOM_CYLINDER, pb.GEOM_CYLINDER],
        collisionFramePositions=[(0, 0, z_body), (0, 0, z_neck)],
        **kw,
    )
    vis = pb.createVisualShapeArray(
        [pb.GEOM_CYLINDER, pb.GEOM_CYLINDER],
        visualFramePositions=[(0, 0, z_body), (0, 0, z_neck)],
        rgbaColors=[rgba, rgba],
        **kw,
    )
    body = pb.createMultiBody(mass, col, vis, PARKED, physicsClientId=client)
    pb.changeDynamics(
        body,
        -1,
        lateralFriction=friction,
        linearDamping=0.0,
        angularDamping=0.0,
        physicsClientId=client,
    )
    return body


def _visual_body(client: int, shape: int) -> int:
    """A body with a visual shape and nothing else. As a rigid body (maximal coordinates) it
    costs the physics step a fifth of what a multibody does: 41 marker multibodies made the
    pouring scene's step 27 % slower, as rigid bodies 6 % (measured side by side)."""
    return pb.createMultiBody(
        0.0, -1, shape, PARKED, useMaximalCoordinates=True, physicsClientId=client
    )


def clear_column_radius(glass: GlassGeometry) -> float:
    """Radius (m) of a juice column that shows around a clear glass: beyond the corners of the
    wall's polygon (:func:`create_glass`), by half a millimetre."""
    r_mid = glass.inner_radius + glass.wall / 2.0
    half_len = r_mid * np.tan(np.pi / GLASS_SEGMENTS) + glass.wall / 2.0
    return float(np.hypot(r_mid + glass.wall / 2.0, half_len)) + 0.0005


def seen_through_glass(
    juice: tuple[float, float, float, float], glass: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """The colour of juice seen through a clear glass's wall: half the juice's, half the
    glass's (opaque: the renderer draws no blending)."""
    mixed = 0.5 * np.asarray(juice[:3]) + 0.5 * np.asarray(glass[:3])
    return (*mixed.tolist(), 1.0)


class LiquidVisuals:
    """Visual-only markers for the stream, the juice in the glass and the spilled juice.

    Args:
        client: PyBullet client id.
        glass: Glass geometry (the juice column's radius and height).
        rgba: Juice colour.
        stream_markers: Spheres showing particles in flight (subsampled if more fly).
        puddle_markers: Flat discs on the table at spill points (the first ones are kept).
        table_z: Table top height (m).
        glass_rgba: The glass's colour if it is clear, None for an opaque cup. The CPU
            renderer draws every shape opaque (it has no blending), so a clear glass hid the
            juice below the part of its surface the opening shows: 170 ml (3.4 cm of juice)
            looked like an empty glass to the monitor's camera. For a clear glass the juice
            column is drawn just outside the wall, as the glass filled to that level looks,
            in the juice's colour mixed half and half with the glass's (what the wall's tint
            and reflections do to it), so that juice seen through the glass and a puddle beside
            it, seen directly, differ in colour as they do to a camera (with the column in the
            juice's own colour, the VLM confused a drip's puddle at the glass's foot with the
            glass's juice: dripping confirmed 4.9 s after the first drop, against 0.2 s,
            median of 20 dev episodes). An opaque cup's column stays inside the wall.
    """

    def __init__(
        self,
        client: int,
        glass: GlassGeometry,
        rgba: tuple[float, float, float, float],
        stream_markers: int,
        puddle_markers: int,
        table_z: float,
        glass_rgba: tuple[float, float, float, float] | None = None,
    ):
        self.client = client
        self.glass = glass
        self.table_z = table_z
        sphere = pb.createVisualShape(
            pb.GEOM_SPHERE, radius=0.005, rgbaColor=rgba, physicsClientId=client
        )
        self.stream = [_visual_body(client, sphere) for _ in range(stream_markers)]
        disc = pb.createVisualShape(
            pb.GEOM_CYLINDER, radius=0.014, length=0.002, rgbaColor=rgba, physicsClientId=client
        )
        self.puddle = [_visual_body(client, disc) for _ in range(puddle_markers)]
        # The juice column is as tall as the glass; it is lowered so that only the liquid's
        # height shows above the glass bottom, the rest hides inside the (opaque) table.
        clear = glass_rgba is not None
        seen = seen_through_glass(rgba, glass_rgba) if clear else rgba
        column = pb.createVisualShape(
            pb.GEOM_CYLINDER,
            radius=clear_column_radius(glass) if clear else glass.inner_radius * 0.97,
            length=glass.height,
            rgbaColor=seen,
            physicsClientId=client,
        )
        self.column = _visual_body(client, column)
        self.rgba = rgba
        self._colour = {self.column: seen}  # a marker's colour when shown, if not the juice's
        self._hidden: set[int] = set()
        for body in (*self.stream, *self.puddle, self.column):
            self._hide(body)
        self._shown_stream = 0
        self._shown_puddle = 0

    def _hide(self, body: int) -> None:
        """Park a marker out of view, transparent: the renderer skips a shape of alpha 0 (an
        opaque one below the floor still costs its triangles, 1 ms a frame for all of them)."""
        if body in self._hidden:
            return
        c = self.client
        pb.resetBasePositionAndOrientation(body, PARKED, (0.0, 0.0, 0.0, 1.0), c)
        pb.changeVisualShape(body, -1, rgbaColor=(*self.rgba[:3], 0.0), physicsClientId=c)
        self._hidden.add(body)

    def _show(self, body: int, position: tuple[float, float, float] | list[float]) -> None:
        """Put a marker at ``position`` (m, base frame), opaque."""
        c = self.client
        pb.resetBasePositionAndOrientation(body, position, (0.0, 0.0, 0.0, 1.0), c)
        if body in self._hidden:
            rgba = self._colour.get(body, self.rgba)
            pb.changeVisualShape(body, -1, rgbaColor=rgba, physicsClientId=c)
            self._hidden.discard(body)

    def update(
        self,
        in_flight: np.ndarray,
        glass_base: np.ndarray,
        glass_volume: float,
        spill_points: list[np.ndarray],
    ) -> None:
        """Write marker poses from the liquid state (call only before a camera frame)."""
        n = len(self.stream)
        if len(in_flight) > n:
            in_flight = in_flight[np.linspace(0, len(in_flight) - 1, n).astype(int)]
        for i, body in enumerate(self.stream):
            if i < len(in_flight):
                self._show(body, in_flight[i].tolist())
            elif i < self._shown_stream:
                self._hide(body)
        self._shown_stream = min(len(in_flight), n)
        for i in range(self._shown_puddle, min(len(spill_points), len(self.puddle))):
            x, y = spill_points[i][:2]
            self._show(self.puddle[i], (float(x), float(y), self.table_z + 0.001))
        self._shown_puddle = min(len(spill_points), len(self.puddle))
        g = self.glass
        if glass_volume > 0.0:
            top = glass_base[2] + g.level(glass_volume)
            self._show(
                self.column, (float(glass_base[0]), float(glass_base[1]), top - g.height / 2.0)
            )
        else:
            self._hide(self.column)
