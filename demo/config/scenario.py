"""The scenario file: every section a frozen dataclass, loaded strictly from YAML.

Sections: ``task`` (a task name or file), ``world``, ``rates``, ``robot``, ``controller``,
``sensors``, ``camera``, ``randomisation``, ``anomaly`` (``type:`` picks the injector),
``monitor``, ``supervisor``, ``expect``, plus ``name``, ``episodes``, ``seed``, ``split`` and
``models``. Every field is documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

from demo.config.loader import ConfigError, Registered, from_dict, from_registered, load_yaml
from demo.config.seeds import SEED_MAX, Split
from demo.config.task import TaskDefinition, load_task
from detectors import fusion_names
from detectors.sensor_health import HealthLimits
from detectors.shipped import shipped_dir
from detectors.vlm import RECOMMENDED_FRAME_PERIODS
from robots.config import (
    CameraConfig,
    ControllerConfig,
    RandomisationConfig,
    RatesConfig,
    RobotConfig,
    SensorsConfig,
    WorldConfig,
    check_divides,
)
from robots.faults import FAULT_TYPES
from robots.registry import world_type
from skills.supervisor import SupervisorConfig

SCENARIOS_DIR = shipped_dir("scenarios")

ExpertName = Literal["gmr", "vlm", "oracle"]


@dataclass(frozen=True)
class OracleSettings:
    """The oracle expert (``monitor.experts: [oracle]``, demo/run/oracle.py): a perfect detector
    for bounds on prevention, not a monitor to deploy."""

    kind: Literal["onset", "harm", "at_time"] = field(
        default="onset",
        metadata={
            "doc": "onset: latency s after the ground-truth onset; harm: after the harm itself "
            "(first spilled particle, force past the limit); at_time: at latency s of "
            "episode time (a forced decision, as moe-demo ponr uses)"
        },
    )
    latency: float = field(default=0.0, metadata={"min": 0.0, "doc": "s"})


@dataclass(frozen=True)
class MonitorSettings:
    """The mixture-of-experts monitor: which experts, how they are fused and filtered."""

    experts: tuple[ExpertName, ...] = field(default=("gmr", "vlm"), metadata={"doc": "experts"})
    fusion: str = field(
        default="winner_takes_all",
        metadata={"doc": "a registered fusion rule (detectors.fusion_names())"},
    )
    alpha: float | None = field(
        default=None,
        metadata={
            "min": 0.0,
            "doc": "GMR confidence scale (eq. 5), on both sides of the threshold; null: the "
            "model file's alpha and alpha_normal, which training calibrates on held-out episodes",
        },
    )
    window: int = field(default=8, metadata={"min": 1, "max": 200, "doc": "majority filter"})
    tie_order: tuple[ExpertName, ...] = field(
        default=("vlm", "gmr"), metadata={"doc": "who wins a confidence tie (paper: VLM)"}
    )
    max_frame_age: float | Literal["auto"] | None = field(
        default="auto",
        metadata={
            "min": 0.0,
            "exclusive_min": True,
            "doc": "s a camera may go without a frame, or a frame may be old, before the VLM "
            "abstains and the decision names a camera fault (auto: 3 camera periods, e.g. "
            "0.24 s at 12.5 Hz: two frames lost still hold, a third is a fault; null: no "
            "limit)",
        },
    )
    bias_force: float | None = field(
        default=None,
        metadata={
            "min": 0.0,
            "exclusive_min": True,
            "doc": "N (plus 2 % of the force) by which the wrist's force may move away from "
            "the arm's joint-torque estimate of it (since the episode began) before the "
            "wrist is named biased and the GMR abstains (docs/faults.md); above the "
            "estimate's own error, which is the robot's: 0.5 suits the simulated arm (the "
            "fault scenarios set it); null: no bias check",
        },
    )
    bias_time: float = field(
        default=HealthLimits().bias_time,
        metadata={
            "min": 0.0,
            "exclusive_min": True,
            "doc": "s over which the gap between the two readings is taken as a median (the "
            "episode's first such span is the reference): a biased wrist is named about half "
            "of it after its bias reached bias_force",
        },
    )
    oracle: OracleSettings = field(
        default_factory=OracleSettings, metadata={"doc": "the oracle expert, if named"}
    )
    inference_threads: int = field(
        default=1,
        metadata={
            "min": 1,
            "max": 64,
            "doc": "torch intra-op threads for the VLM's per-frame inference, set when the "
            "monitor is built; torch's default (one per core) spins against other processes",
        },
    )

    def __post_init__(self) -> None:
        if not self.experts:
            raise ValueError("experts: name at least one expert (gmr, vlm, oracle)")
        if len(set(self.experts)) != len(self.experts):
            raise ValueError(f"experts: each expert once, got {list(self.experts)}")
        if self.fusion not in fusion_names():
            raise ValueError(
                f"fusion: unknown rule {self.fusion!r}; registered: {', '.join(fusion_names())}"
            )


@dataclass(frozen=True)
class Expectations:
    """Goals a suite checks its figures against (each optional; ``moe-demo suite`` prints the
    figures whose 95 % Wilson interval does not clear their goal).

    A minimum is cleared when the interval's lower bound reaches it, a maximum when the upper
    bound stays at or under it: the episodes must show the goal is met, not merely allow it.
    """

    prevention_rate: float | None = field(
        default=None,
        metadata={"min": 0.0, "max": 1.0, "doc": "minimum prevention rate (harm-bound pairs)"},
    )
    false_alarm_rate: float | None = field(
        default=None,
        metadata={"min": 0.0, "max": 1.0, "doc": "maximum false-alarm rate (nominal pairs)"},
    )
    task_success_rate: float | None = field(
        default=None,
        metadata={"min": 0.0, "max": 1.0, "doc": "minimum closed-loop task success rate"},
    )


@dataclass(frozen=True)
class Scenario:
    """One runnable scenario: the simulated setup, the anomaly, the monitor and the reaction."""

    name: str = field(default="scenario", metadata={"doc": "shown in tables and logs"})
    task: str = field(default="", metadata={"doc": "task name (scenarios/tasks/NAME.yaml) or path"})
    episodes: int = field(default=1, metadata={"min": 1, "max": 100000, "doc": "episodes per run"})
    seed: int = field(
        default=0,
        metadata={
            "min": 0,
            "max": SEED_MAX,
            "doc": "episode i of the dev split draws from default_rng([seed, i])"
            " (demo/config/seeds.py)",
        },
    )
    split: Split = field(
        default="dev",
        metadata={
            "doc": "seed stream: dev (tuning may look at it) or test (reported figures only; "
            "default_rng([seed, i, 0x74657374])); the commands' --split sets it"
        },
    )
    models: str = field(default="", metadata={"doc": "model directory; default models/TASK"})
    world: WorldConfig = field(default_factory=WorldConfig, metadata={"doc": "physics engine"})
    rates: RatesConfig = field(default_factory=RatesConfig, metadata={"doc": "loop rates"})
    robot: RobotConfig | None = field(
        default=None, metadata={"doc": "the arm; default: the task world's own"}
    )
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    camera: CameraConfig | None = field(default_factory=CameraConfig)
    randomisation: RandomisationConfig = field(default_factory=RandomisationConfig)
    anomaly: object | None = field(
        default=None,
        metadata={
            "doc": "injected anomaly (type: one of the task world's anomalies); null = nominal",
            "registered": True,
        },
    )
    faults: tuple[Annotated[object, Registered(FAULT_TYPES)], ...] = field(
        default=(),
        metadata={
            "doc": "sensor faults, each a mapping with type: (robots/faults.py: camera_drop, "
            "camera_freeze, camera_delay, wrench_spikes, wrench_drift, wrench_saturation, "
            "late_tick), drawn per episode from a stream of their own; combine with any anomaly"
        },
    )
    monitor: MonitorSettings = field(default_factory=MonitorSettings)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    descriptions: Mapping[str, str] = field(
        default_factory=dict,
        metadata={
            "doc": "skill id -> the text the monitor is given instead of the task file's "
            "description (a user's own wording); the skills' motions are unchanged"
        },
    )
    expect: Expectations = field(
        default_factory=Expectations, metadata={"doc": "goals the suite checks (optional)"}
    )

    def __post_init__(self) -> None:
        if self.camera is not None:
            check_divides(
                "camera.rate_hz",
                self.camera.rate_hz,
                "rates.monitor_hz",
                self.rates.monitor_hz,
                " (frames arrive on monitor ticks)",
            )
        if "vlm" in self.monitor.experts and self.camera is None:
            raise ValueError("monitor.experts includes vlm but the scenario has no camera section")
        age = self.monitor.max_frame_age
        if self.camera is not None and isinstance(age, (int, float)) and self.camera.latency >= age:
            raise ValueError(
                f"camera.latency={self.camera.latency:g} s must be under "
                f"monitor.max_frame_age={age:g} s, or every frame arrives too old to judge"
            )

    @property
    def anomaly_type(self) -> str:
        return "none" if self.anomaly is None else str(self.anomaly.type)


Overrides = tuple[tuple[str, Any], ...]  # (dotted key, value), e.g. ("monitor.window", 4)


def apply_overrides(data: dict, overrides: Overrides, source: str) -> dict:
    """``data`` with each dotted key set to its value (sections made as needed), as if the
    file had said so; the schema then validates the result like any file."""
    out = copy.deepcopy(data)
    for key, value in overrides:
        parts = key.split(".")
        node = out
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                where = ".".join(parts[: depth + 1])
                raise ConfigError(source, key, f"{where} is a value, not a section")
            node = child
        node[parts[-1]] = value
    return out


def load_scenario_and_task(
    path: str | Path, overrides: Overrides = ()
) -> tuple[Scenario, TaskDefinition | None]:
    """Load and validate a scenario YAML file and the task it names (None if it names none).

    The ``anomaly`` section is checked against the anomalies of the task's world (a pouring
    scenario cannot name ``box_missed``), and a ``skill`` it names must be one of the task's.
    ``overrides`` set fields by their dotted path before validation (``moe-demo sweep``).

    Raises:
        ConfigError: The scenario or its task file does not fit its schema.
    """
    source = str(path)
    data = apply_overrides(load_yaml(path), overrides, source)
    anomaly = data.pop("anomaly", None)
    scenario = _with_frame_age(from_dict(Scenario, data, source), source)
    task = load_task(scenario.task, relative_to=Path(path)) if scenario.task else None
    if task is not None and scenario.descriptions:
        task = _with_descriptions(task, scenario.descriptions, source)
    if anomaly is None:
        return scenario, task
    if task is None:
        raise ConfigError(source, "anomaly", "an anomaly needs a task: add task: (e.g. pouring)")
    accepted = world_type(task.world.type).anomalies
    config = from_registered(accepted, anomaly, source, "anomaly", f"task {task.name}")
    skill = getattr(config, "skill", None)
    skills = [s.id for s in task.skills]
    if skill is not None and skill not in skills:
        raise ConfigError(
            source, "anomaly.skill", f"unknown skill {skill!r}; task {task.name} has {skills}"
        )
    return replace(scenario, anomaly=config), task


def ideal_sensing(scenario: Scenario) -> Scenario:
    """``scenario`` with sensors free of systematic error: frames arrive as they are taken (no
    ``camera.latency`` or ``latency_jitter``) and the wrist reads without bias (no
    ``sensors.rest_wrench`` or ``force_bias``, no ``randomisation.wrench_bias``); the noise and
    the low-pass stay as the file says."""
    camera = scenario.camera
    if camera is not None:
        camera = replace(camera, latency=0.0, latency_jitter=0.0)
    sensors = replace(scenario.sensors, rest_wrench=(0.0,) * 6, force_bias=(0.0,) * 3)
    randomisation = replace(scenario.randomisation, wrench_bias=0.0)
    return replace(scenario, camera=camera, sensors=sensors, randomisation=randomisation)


def _with_frame_age(scenario: Scenario, source: str) -> Scenario:
    """The scenario with ``monitor.max_frame_age: auto`` made a number of seconds: three of
    its camera's periods (none without a camera).

    Raises:
        ConfigError: The camera's latency is not under that age.
    """
    if scenario.monitor.max_frame_age != "auto":
        return scenario
    periods = RECOMMENDED_FRAME_PERIODS
    age = None if scenario.camera is None else periods * scenario.camera.period
    try:
        return replace(scenario, monitor=replace(scenario.monitor, max_frame_age=age))
    except ValueError as err:
        raise ConfigError(source, "camera.latency", str(err)) from None


def _with_descriptions(
    task: TaskDefinition, descriptions: Mapping[str, str], source: str
) -> TaskDefinition:
    """The task with the scenario's skill descriptions in place of its own."""
    skills = [s.id for s in task.skills]
    for skill in descriptions:
        if skill not in skills:
            raise ConfigError(
                source, f"descriptions.{skill}", f"unknown skill; task {task.name} has {skills}"
            )
    renamed = tuple(
        replace(s, description=descriptions.get(s.id, s.description)) for s in task.skills
    )
    return replace(task, skills=renamed)


def load_scenario(path: str | Path, overrides: Overrides = ()) -> Scenario:
    """Load and validate a scenario YAML file (:func:`load_scenario_and_task` without the task)."""
    return load_scenario_and_task(path, overrides)[0]


def nominal_scenario(task: str) -> Scenario:
    """``scenarios/TASK/nominal.yaml``, the base every scenario of the task extends (or the
    schema's defaults if the task has none): the settings a task's models are made with."""
    path = SCENARIOS_DIR / task / "nominal.yaml"
    return load_scenario(path) if path.exists() else Scenario(name=f"{task}_nominal", task=task)


def task_scenarios(task: str) -> list[Path]:
    """The task's shipped scenario files (``scenarios/TASK/*.yaml``), nominal first."""
    paths = sorted((SCENARIOS_DIR / task).glob("*.yaml"))
    return sorted(paths, key=lambda p: p.stem != "nominal")
