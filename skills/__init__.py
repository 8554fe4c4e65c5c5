"""Skills: Cartesian DMPs, skill definitions, the task executor and the supervisor.

Talks to a robot only through :class:`skills.robot.Robot`; imports nothing of PyBullet.
"""

from skills.dmp import FORMAT_VERSION as DMP_FORMAT_VERSION
from skills.dmp import CartesianDMP, Demonstration
from skills.executor import ExecutorSettings, Outcome, TaskExecutor, Tick
from skills.features import FEATURE_SIZES, compute_features
from skills.keyframes import ReferenceMotion, quat_from_rpy
from skills.library import (
    ExpectedState,
    GMRFeatures,
    Keyframe,
    RelativePose,
    SkillDefinition,
)
from skills.motion import Halt, MotionError, MotionLimits, MotionState, MotionTarget, MoveTo
from skills.robot import Robot
from skills.supervisor import POLICIES, SupervisorConfig, make_policy

__all__ = [
    "DMP_FORMAT_VERSION",
    "FEATURE_SIZES",
    "POLICIES",
    "CartesianDMP",
    "Demonstration",
    "ExecutorSettings",
    "ExpectedState",
    "GMRFeatures",
    "Halt",
    "Keyframe",
    "MotionError",
    "MotionLimits",
    "MotionState",
    "MotionTarget",
    "MoveTo",
    "Outcome",
    "ReferenceMotion",
    "RelativePose",
    "Robot",
    "SkillDefinition",
    "SupervisorConfig",
    "TaskExecutor",
    "Tick",
    "compute_features",
    "make_policy",
    "quat_from_rpy",
]
