"""Box-grasping world without long simulation: task file, registry, URDF, passive slides."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet_data
import pytest

from demo.config.task import load_task
from robots.box_grasping import BoxGraspingConfig, BoxGraspingWorld, SlidesLockedConfig
from robots.box_grasping import gripper as G
from robots.registry import WORLD_CONFIGS, world_type


def test_task_file_loads_with_four_skills_in_the_box_frame():
    task = load_task("box_grasping")
    assert isinstance(task.world, BoxGraspingConfig)
    assert [s.id for s in task.skills] == ["approach", "push_down", "move_closer", "rotate"]
    for s in task.skills:
        assert s.object == "box_target" and s.features_frame == "box"
        assert s.gmr is not None and s.gmr.n_components == 2
        assert tuple(s.gmr.inputs) == ("pos_rel", "rot_rel")
        assert tuple(s.gmr.outputs["force"]) == ("force",)
        assert s.retreat is not None
        g = s.expected_state_table()
        assert g(0.0) == {"pre"} and g(1.0) == {"effect"}


def test_registered_world_and_anomalies():
    assert WORLD_CONFIGS["box_grasping"] is BoxGraspingConfig
    anomalies = world_type("box_grasping").anomalies
    names = ["box_missed", "pull_tensioning", "push_free_space", "slides_locked"]
    assert sorted(anomalies) == names
    for name, config in anomalies.items():
        assert config().type == name


def test_committed_urdf_is_what_the_generator_makes():
    panda = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    assert G.ASSET.read_text() == G.generate(panda), "run python -m robots.box_grasping.gripper"
    path = Path(G.materialise_urdf())
    assert path.exists() and "package://" not in path.read_text()


def test_slides_are_passive_and_rest_at_the_stop_in_free_air():
    with BoxGraspingWorld(BoxGraspingConfig(), np.random.default_rng(0)) as world:
        panda = world.robot.panda
        assert panda.finger_joints == [] and len(panda.passive_joints) == 2
        for _ in range(300):
            world.robot.step()
        # Preloaded springs hold the slides against their extended stop (q = 0).
        assert max(abs(q) for q in world.slide_q) < 1e-4
        assert np.linalg.norm(world.robot.wrench()[:3]) < 0.5  # N: tool weight compensated
        values = world.log_values()
        assert all(np.isfinite(v) for v in values.values())
        box, target = world.robot.object_pose("box")[0], world.robot.object_pose("box_target")[0]
        assert box == pytest.approx(target, abs=1e-4)  # m: nominally the plan is the box


def test_locked_slides_do_not_yield():
    cfg = SlidesLockedConfig(position=0.0, max_force=3000.0)
    with BoxGraspingWorld(BoxGraspingConfig(), np.random.default_rng(0), anomaly=cfg) as world:
        for _ in range(100):
            world.robot.step()
        assert max(abs(q) for q in world.slide_q) < 1e-3
