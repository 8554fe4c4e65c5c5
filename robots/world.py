"""The PyBullet world: one physics client, a floor and a table, deterministic settings.

Frames: the world frame is the robot base frame (z up, the table top at ``table_height``).
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import pybullet as pb
import pybullet_data

from robots.camera import Scenery
from robots.config import RatesConfig, WorldConfig

TABLE_HALF_EXTENTS = (0.6, 0.6, 0.02)  # m
TABLE_CENTRE_XY = (0.45, 0.0)  # m, in front of the robot base
TABLE_RGBA = (0.62, 0.5, 0.38, 1.0)


def add_scenery(client: int, config: WorldConfig) -> tuple[int, int]:
    """Add the table and the floor to ``client``; returns their ids (table, floor)."""
    top = config.table_height
    hz = TABLE_HALF_EXTENTS[2]
    table = pb.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS, physicsClientId=client
        ),
        baseVisualShapeIndex=pb.createVisualShape(
            pb.GEOM_BOX,
            halfExtents=TABLE_HALF_EXTENTS,
            rgbaColor=TABLE_RGBA,
            physicsClientId=client,
        ),
        basePosition=(TABLE_CENTRE_XY[0] - 0.15, TABLE_CENTRE_XY[1], top - hz),
        physicsClientId=client,
    )
    plane = str(Path(pybullet_data.getDataPath()) / "plane.urdf")
    floor = pb.loadURDF(plane, (0.0, 0.0, top - 0.75), physicsClientId=client)
    return table, floor


class World:
    """Owns a PyBullet client and re-applies every solver setting after each reset.

    PyBullet keeps some settings across ``resetSimulation`` (``contactBreakingThreshold``) and
    drops others (``numSolverIterations``); setting all of them after every reset is the only way
    to get the same physics each episode.
    """

    def __init__(self, config: WorldConfig | None = None, rates: RatesConfig | None = None):
        self.config = config or WorldConfig()
        self.rates = rates or RatesConfig()
        self.client = pb.connect(pb.GUI if self.config.gui else pb.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not connect to PyBullet (is another GUI already open?)")
        self.step_count = 0
        self.table_id = -1
        self.floor_id = -1
        self.reset()

    @property
    def dt(self) -> float:
        """Physics step in s."""
        return self.rates.physics_dt

    @property
    def scenery(self) -> Scenery | None:
        """The table and the floor, which never move: a camera keeps them as a background
        (:class:`robots.camera.Camera`). None in the GUI, where hiding them would flicker."""
        if self.config.gui:
            return None
        return Scenery((self.table_id, self.floor_id), partial(add_scenery, config=self.config))

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset."""
        return self.step_count * self.dt

    def reset(self) -> None:
        """Empty the world, then rebuild floor and table with the configured settings."""
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        pb.setGravity(0.0, 0.0, self.config.gravity, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.dt,
            numSolverIterations=self.config.solver_iterations,
            numSubSteps=0,
            contactBreakingThreshold=self.config.contact_breaking_threshold,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        if self.config.gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=c)
        self.table_id, self.floor_id = add_scenery(c, self.config)
        self.step_count = 0

    def step(self) -> None:
        """Advance one physics step."""
        pb.stepSimulation(physicsClientId=self.client)
        self.step_count += 1

    def close(self) -> None:
        """Disconnect the client (safe to call twice)."""
        if self.client >= 0 and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def weld_to_link(client: int, parent: int, link: int, child: int, max_force: float) -> int:
    """Fix ``child``'s base to ``parent``'s ``link`` where it is now; returns the constraint.

    PyBullet's constraint frames are relative to the parent link's centre-of-mass frame, so the
    child's present pose is expressed in that frame. ``max_force`` (N) bounds the weld.
    """
    child_pos, child_quat = pb.getBasePositionAndOrientation(child, physicsClientId=client)
    state = pb.getLinkState(parent, link, physicsClientId=client)
    inv_pos, inv_quat = pb.invertTransform(state[0], state[1])
    rel_pos, rel_quat = pb.multiplyTransforms(inv_pos, inv_quat, child_pos, child_quat)
    constraint = pb.createConstraint(
        parent,
        link,
        child,
        -1,
        pb.JOINT_FIXED,
        (0.0, 0.0, 0.0),
        rel_pos,
        (0.0, 0.0, 0.0),
        rel_quat,
        (0.0, 0.0, 0.0, 1.0),
        physicsClientId=client,
    )
    pb.changeConstraint(constraint, maxForce=max_force, physicsClientId=client)
    return constraint
