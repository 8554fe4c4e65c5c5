"""``moe-demo train TASK``: demonstrations -> DMPs and GMR; executions -> VLM dataset -> VLM.

1. Kinesthetic demonstrations (the paper's counts, the task file's ``training`` section): the
   scripted reference motion performed with human-like variability in the nominal world.
   DMPs per skill are learned from them; their monitor features train the GMR expert.
2. Autonomous runs (box grasping: 3): the learned DMPs executed nominally, their features added
   to the GMR data (the paper's 3 kinesthetic + 3 autonomous).
3. A teleoperation-style dataset for the VLM: DMP executions across the task's scenarios
   (nominal and every anomaly) under randomisation, camera frames labelled
   {pre, effect, unsatisfied} from simulator state (:meth:`TaskWorld.vlm_label`; a frame that
   cannot show its state, such as a spill the arm hides, is kept unlabelled and left out),
   split into training and validation by episode.
4. The VLM is trained; every model is written with its provenance.

Seeds: training episodes draw from ``default_rng([training.seed, stage, ...])``; scenarios used
for evaluation draw from ``default_rng([scenario.seed, episode])``, a different stream.
"""

from __future__ import annotations

import hashlib
import json
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch

from demo.config.loader import ConfigError
from demo.config.scenario import (
    SCENARIOS_DIR,
    Scenario,
    load_scenario,
    nominal_scenario,
    task_scenarios,
)
from demo.config.task import ExtraViews, TaskDefinition, load_task
from demo.parallel import parallel_map
from demo.run.models import TaskModels, models_dir, save_dmps
from demo.run.rollout import Harness, Rollout, build_rollout, build_world
from demo.training.manifest import write_manifest
from detectors import CLASS_NAMES, GMRExpert, VLMTrainConfig, save_gmr_expert, train_vlm
from detectors.calibration import familiarity_weight, fit_gmr_alpha, gmr_confidence_of, reliability
from detectors.contracts import ExpertOutput
from detectors.vlm import verdict_probability, vlm_decision
from robots.camera import Camera
from robots.config import RobotConfig
from robots.visual_model import ASSET_DIR
from skills.demonstration import perform_reference
from skills.dmp import CartesianDMP
from skills.executor import Tick
from skills.library import expected_state_tables

DMP_SUBSTEP = 0.005  # s: 0.2 mm RMS against 1 ms substeps, at half the cost
# The GMR's alpha before calibration (and with ``--no-vlm``, which collects no held-out ticks).
DEFAULT_ALPHA = 2.0


def training_rates(task: TaskDefinition, scenario: Scenario) -> Scenario:
    """``scenario`` with the monitor rate training records at (``training.monitor_hz``, if the
    task file sets one): the models are then made as they were at that rate, whatever rate
    the scenario files run the monitor at."""
    hz = task.training.monitor_hz
    if hz is None or hz == scenario.rates.monitor_hz:
        return scenario
    try:
        rates = replace(scenario.rates, monitor_hz=float(hz))
    except ValueError as err:  # a rate the control loop cannot tick on
        raise ConfigError(
            f"scenarios/tasks/{task.name}.yaml", "training.monitor_hz", str(err)
        ) from None
    return replace(scenario, rates=rates)


# --- stage 1 and 2: demonstrations ------------------------------------------------------------


def _demonstrate(args: tuple) -> dict:
    scenario, task, seed = args
    rng = np.random.default_rng(seed)
    world = build_world(replace(scenario, anomaly=None), task, rng)
    try:
        records = perform_reference(
            world.robot,
            task.skills,
            rng,
            task.training.variability,
            control_steps_per_tick=scenario.rates.control_steps_per_monitor,
            on_tick=[lambda skill, progress, _features: world.on_tick(skill, progress)],
        )
        ok = world.success()
    finally:
        world.close()
    return {"records": records, "success": ok}


def _data_rollout(
    scenario: Scenario,
    task: TaskDefinition,
    dmps: dict[str, CartesianDMP],
    seed: tuple,
    camera_period: float | None,
    collect: Callable[[Tick], None],
) -> Rollout:
    """An open-loop, unmonitored execution of the learned DMPs on the training stream, with a
    data collector on every tick (and camera frames every ``camera_period`` s, if given)."""
    harness = Harness(
        rng=np.random.default_rng(seed),
        monitor=False,
        record=False,
        camera_period=camera_period,
        hooks_post=(collect,),
    )
    models = TaskModels(task.name, dmps)
    return build_rollout(scenario, task, models, policy="none", harness=harness)


def _autonomous(args: tuple) -> dict:
    scenario, task, dmps, seed = args
    features: dict[str, dict[str, list]] = {}

    def keep(tick: Tick) -> None:
        if tick.phase == "skill":
            per = features.setdefault(tick.skill, {})
            for name, value in tick.observation.features.items():
                per.setdefault(name, []).append(value)

    with _data_rollout(replace(scenario, anomaly=None), task, dmps, seed, None, keep) as rollout:
        outcome = rollout.run()
        ok = rollout.world.success() and outcome.status == "success"
    return {
        "features": {s: {k: np.asarray(v) for k, v in f.items()} for s, f in features.items()},
        "success": ok,
    }


def autonomous_scenarios(task: TaskDefinition, nominal: Scenario, count: int) -> list[Scenario]:
    """The scenarios the autonomous runs execute, one per run: the nominal one with the task
    file's ``training.autonomous_variety`` applied (as ``moe-demo sweep --set`` would).

    A variety range ``[low, high]`` is spread evenly over the runs, run i at
    ``low + (high - low) i / (count - 1)``, so that the runs reach both ends of the range: the
    paper's thresholds are the largest training distance, and where 8 runs drew a pouring
    fill from 0.3-0.9 at random, the heaviest bottle is below 0.85 in half of trainings
    (``(0.55 / 0.6)^8``), lighter than bottles the scenario files hold (0.75-0.85). Any other
    value is applied to every run as given.

    Raises:
        ConfigError: A key or value the scenario schema refuses, naming the task file's key.
    """
    variety = task.training.autonomous_variety
    if not variety:
        return [training_rates(task, nominal)] * count
    path = SCENARIOS_DIR / task.name / "nominal.yaml"
    runs = []
    for i in range(count):
        point = {key: _spread(value, i, count) for key, value in variety.items()}
        try:
            varied = load_scenario(path, tuple(point.items()))
        except ConfigError as err:
            raise ConfigError(
                f"scenarios/tasks/{task.name}.yaml", "training.autonomous_variety", str(err)
            ) from None
        runs.append(training_rates(task, varied))  # outside the try: its error names its key
    return runs


def _spread(value: Any, i: int, count: int) -> Any:
    """Run ``i`` of ``count``'s share of a variety value: a range ``[low, high]`` of numbers
    becomes the point ``[v, v]`` (still a range, so the episode's generator draws as it would
    from the range), evenly spaced from low to high; anything else stays."""
    numbers = (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )
    if not numbers:
        return value
    low, high = (float(v) for v in value)
    v = low if count < 2 else low + (high - low) * i / (count - 1)
    return [v, v]


def fit_dmps(task: TaskDefinition, records: list[list]) -> dict[str, CartesianDMP]:
    """One DMP per skill from every demonstration of it (learned in its object frame)."""
    dmps = {}
    for i, skill in enumerate(task.skills):
        demos = [rec[i].demonstration() for rec in records]
        poses = [rec[i].object_pose for rec in records]
        dmp = CartesianDMP(
            n_basis=task.training.dmp_basis,
            alpha_err=task.training.phase_stop_gain,
            max_substep=DMP_SUBSTEP,
        )
        dmps[skill.id] = dmp.fit(demos, object_poses=poses)
    return dmps


def fit_task_gmr(
    task: TaskDefinition, episodes: dict[str, list[dict]], alpha: float, seed: int
) -> GMRExpert:
    """The GMR expert of every skill with a ``gmr`` section, from its episodes' features."""
    specs = {s.id: s.gmr_spec() for s in task.skills if s.gmr is not None}
    return GMRExpert.fit({k: episodes[k] for k in specs}, specs, alpha=alpha, seed=seed)


# --- stage 3: the VLM dataset -------------------------------------------------------------------


def _arm_visual(scenario: Scenario) -> str:
    """How the scenario's camera draws the arm: ``full``, or ``decimated:`` and the SHA-1 of
    the decimated meshes' manifest (a VLM sees one of them; another needs a retrain)."""


    visual = (scenario.robot or RobotConfig()).visual
    if visual != "decimated":
        return visual
    digest = hashlib.sha1((ASSET_DIR / "manifest.json").read_bytes()).hexdigest()[:12]
    return f"decimated:{digest}"


def wordings(task: TaskDefinition, seed: tuple) -> dict[str, str]:
    """One description per skill for a VLM-data episode: the task file's or one of its
    ``training.vlm.paraphrases``, drawn uniformly from a stream of the episode's own."""
    rng = np.random.default_rng([*seed, 0x7465787])  # "text": independent of the episode's rng
    out = {}
    for skill in task.skills:
        options = (skill.description, *task.training.vlm.paraphrases.get(skill.id, ()))
        out[skill.id] = options[int(rng.integers(len(options)))]
    return out


def gmr_margin(output: ExpertOutput, modalities: Sequence[str]) -> float:
    """``|epsilon - 1|`` of the modality that set the GMR's confidence (eq. 5 is monotone in
    it): the largest excess among anomalous modalities, else the smallest epsilon's gap."""
    eps = [output.details[f"{m}/epsilon"] for m in modalities]
    if output.anomaly:
        return max(e - 1.0 for e in eps if e > 1.0)
    return 1.0 - max(eps)


_FRAME_ARRAYS = ("frames", "labels", "progress")  # one entry per camera frame
_EPISODE_ARRAYS = (*_FRAME_ARRAYS, "gmr")  # "gmr": one row per monitor tick
_EPISODE_LISTS = ("texts", "skills")  # one entry per camera frame
UNLABELLED = -1  # a dataset label: the frame cannot show its state (left out of training)


def label_index(label: str | None) -> int:
    """A frame's label as stored in the VLM dataset: its class index, or ``UNLABELLED``."""
    return UNLABELLED if label is None else CLASS_NAMES.index(label)


def labelled(episode: dict) -> dict:
    """A dataset episode without its unlabelled frames (its per-frame arrays and lists; the
    GMR's rows are per monitor tick and stay)."""
    keep = episode["labels"] != UNLABELLED
    out = dict(episode)
    for key in _FRAME_ARRAYS:
        out[key] = episode[key][keep]
    for key in _EPISODE_LISTS:
        out[key] = [v for v, k in zip(episode[key], keep, strict=True) if k]
    return out


VIEW_STREAM = 7  # appended to an episode's seed: the random stream of its extra views


def moved_camera(camera: Camera, views: ExtraViews, rng: np.random.Generator) -> Camera:
    """``camera`` with its eye, aim and light moved uniformly within ``views``' jitters. It
    draws the whole scene each frame: a kept background pays only over many frames."""
    shifts = [rng.uniform(-j, j, 3) for j in (views.eye_jitter, views.target_jitter)]
    light = rng.uniform(-views.light_jitter, views.light_jitter, 3)
    return camera.moved(*shifts, light).whole_scene()


def _vlm_episode(args: tuple) -> dict:
    scenario, task, dmps, seed, camera_hz, gmr = args
    frames, labels, texts, frame_skill, frame_progress = [], [], [], [], []
    gmr_rows: list[tuple[float, bool, bool]] = []  # (margin, verdict, ground truth) per tick
    descriptions = wordings(task, seed)
    views = task.training.vlm.views
    # The extra views draw from a stream of their own: the simulation's draws, and so the
    # monitor camera's frames, stay what they are without views.
    view_rng = np.random.default_rng((*seed, VIEW_STREAM))
    world = None
    current = [None]

    def add(frame: np.ndarray, label: str | None, tick: Tick) -> None:
        frames.append(frame)
        labels.append(label_index(label))
        texts.append(descriptions[tick.skill])
        frame_skill.append(tick.skill)
        frame_progress.append(tick.progress)

    def keep(tick: Tick) -> None:
        if tick.observation.frame is not None:
            add(tick.observation.frame, world.vlm_label(tick.skill, tick.progress), tick)
            for _ in range(views.count):
                camera = moved_camera(world.robot.camera, views, view_rng)
                add(camera.render(), world.vlm_label(tick.skill, tick.progress, camera), tick)
        if gmr is not None and tick.phase == "skill" and tick.skill in gmr.skills:
            if current[0] != tick.skill:
                gmr.reset(tick.skill)
                current[0] = tick.skill
            out = gmr.step(tick.observation)
            if out.confidence > 0.0:  # not an abstention
                modalities = gmr.models[tick.skill].modalities
                gmr_rows.append((gmr_margin(out, modalities), out.anomaly, world.ground_truth()))

    with _data_rollout(scenario, task, dmps, seed, 1.0 / camera_hz, keep) as rollout:
        world = rollout.world
        rollout.run()
    return {
        "frames": np.asarray(frames, np.uint8),
        "labels": np.asarray(labels),
        "texts": texts,
        "skills": frame_skill,
        "progress": np.asarray(frame_progress, float),
        "gmr": np.asarray(gmr_rows, float).reshape(-1, 3),
    }


def write_dataset(path: Path, episodes: list[dict]) -> None:
    """The VLM-data episodes as one ``.npz`` (arrays per episode, keyed ``KEY/i``)."""
    arrays = {}
    for i, e in enumerate(episodes):
        for key in _EPISODE_ARRAYS:
            arrays[f"{key}/{i}"] = e[key]
        for key in _EPISODE_LISTS:
            arrays[f"{key}/{i}"] = np.asarray(e[key], dtype=str)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, episodes=len(episodes), **arrays)


def read_dataset(path: Path) -> list[dict]:
    """The VLM-data episodes of a file :func:`write_dataset` wrote (``train --dataset``)."""
    with np.load(path) as data:
        n = int(data["episodes"])
        return [
            {
                **{key: data[f"{key}/{i}"] for key in _EPISODE_ARRAYS},
                **{key: data[f"{key}/{i}"].tolist() for key in _EPISODE_LISTS},
            }
            for i in range(n)
        ]


def vlm_data_scenarios(task: TaskDefinition) -> list[tuple[str, Path, Scenario]]:
    """The scenarios the VLM's data is collected in, as (name, file, scenario): the task's
    scenario files (named by their stems) with the task file's ``training.vlm.variety`` applied
    (``*`` to every file, a stem to its own), then its ``training.vlm.scenes``: extra nominal
    scenes, each the nominal file with its variety (``*``'s and its own) and the scene's keys.

    Raises:
        ConfigError: ``variety`` names no file, ``episodes`` neither a file nor a scene, a
            scene takes a file's name or the task has no nominal file, or a key or value is
            one the scenario schema refuses.
    """
    paths = task_scenarios(task.name)
    plan = task.training.vlm
    stems = {p.stem for p in paths}
    files = ", ".join(sorted(stems))
    nominal = next((p for p in paths if p.stem == "nominal"), None)
    for key, unknown, what in (
        (
            "variety",
            set(plan.variety) - stems - {"*"},
            f"no scenario file of that name; the task's files: {files} (or * for all)",
        ),
        (
            "episodes",
            set(plan.episodes) - stems - set(plan.scenes),
            f"no scenario file or scene of that name; the task's files: {files}",
        ),
        (
            "scenes",
            set(plan.scenes) & (stems | {"*"}),
            "a scenario file (or the wildcard) has that name; name the scene otherwise",
        ),
        (
            "scenes",
            set(plan.scenes) if nominal is None else set(),
            f"a scene is the task's nominal.yaml varied, and the task has none: {files}",
        ),
    ):
        if unknown:
            raise ConfigError(
                f"scenarios/tasks/{task.name}.yaml",
                f"training.vlm.{key}.{sorted(unknown)[0]}",
                what,
            )

    def varied(path: Path, keys: Mapping[str, Any]) -> Scenario:
        overrides = {**plan.variety.get("*", {}), **plan.variety.get(path.stem, {}), **keys}
        return training_rates(task, load_scenario(path, tuple(overrides.items())))

    out = [(path.stem, path, varied(path, {})) for path in paths]
    out += [(name, nominal, varied(nominal, keys)) for name, keys in plan.scenes.items()]
    return out


def vlm_data_plan(task: TaskDefinition) -> list[tuple[str, Scenario, int]]:
    """:func:`vlm_data_scenarios` as (name, scenario, episode count), in the order the VLM's
    data is collected (and a ``--dataset`` file keeps its episodes): new scenes go last, so
    adding one leaves the seeds of the others' episodes as they were."""
    plan = task.training.vlm
    return [
        (
            name,
            scenario,
            plan.episodes.get(
                name,
                plan.nominal_episodes if scenario.anomaly is None else plan.episodes_per_scenario,
            ),
        )
        for name, _, scenario in vlm_data_scenarios(task)
    ]


def _map(fn: Callable, jobs: Sequence, workers: int, desc: str, progress: bool) -> list:
    return list(parallel_map(fn, jobs, workers, desc, progress))


def _successful(
    fn: Callable,
    prefixes: list,
    count: int,
    seed: int,
    stage: int,
    workers: int,
    desc: str,
    progress: bool,
) -> list[dict]:
    """``count`` successful runs of ``fn`` (the GMR learns what success looks like): run
    ``j`` takes the job arguments ``prefixes[j % len(prefixes)]``, seeds are
    ``(seed, stage, i)`` for i = 0, 1, ..., and a failed run is tried again with the next
    unused seed and its own arguments, until all succeeded (at most 3x ``count`` attempts).
    In the order of their seeds."""
    seeds = {run: run for run in range(count)}
    done: dict[int, dict] = {}
    attempt = count  # the next unused seed
    tries = 0
    pending = list(range(count))
    while pending and tries < 3 * count:
        jobs = [(*prefixes[run % len(prefixes)], (seed, stage, seeds[run])) for run in pending]
        failed = []
        for run, result in zip(pending, _map(fn, jobs, workers, desc, progress), strict=True):
            tries += 1
            if result["success"]:
                done[run] = {**result, "attempt": seeds[run]}
            else:
                seeds[run], attempt = attempt, attempt + 1
                failed.append(run)
        pending = failed
    if pending:
        raise RuntimeError(
            f"{desc}: only {len(done)} of {count} runs succeeded in "
            f"{tries} attempts; check the task's keyframes"
        )
    return sorted(done.values(), key=lambda run: run["attempt"])


# The libraries whose numerics shape the models: the simulated demonstrations (pybullet, numpy),
# the GMR's EM (scikit-learn, scipy) and the VLM (torch). A retrain elsewhere can differ where
# one of them does (a box-grasping GMR retrained in a fresh environment moved its means by up
# to 0.02 while the DMPs agreed to 1e-13), so the provenance names each version.
MODEL_LIBRARIES = ("numpy", "scipy", "scikit-learn", "torch", "pybullet")


def library_versions(names: Sequence[str] = MODEL_LIBRARIES) -> dict[str, str]:
    """Installed version of each distribution in ``names`` ("not installed" if absent)."""
    versions = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


@dataclass
class TrainingReport:
    directory: Path
    provenance: dict


def train_task(
    task_name: str,
    workers: int = 2,
    progress: bool = True,
    out_dir: Path | None = None,
    vlm: bool = True,
    log: Callable[[str], None] = print,
    dataset: Path | None = None,
) -> TrainingReport:
    """Run the whole training pipeline of a task and write its models.

    ``dataset``: a file for the VLM's simulated data (frames, labels, wordings, the GMR's
    calibration rows): read if it exists, else collected and written there, so that a change to
    the VLM's training alone does not re-simulate the episodes. It is only valid for the task
    file, scenarios and DMPs that made it; the caller keeps it with them.
    """
    t_start = time.perf_counter()
    task = load_task(task_name)
    plan = task.training
    running = nominal_scenario(task_name)  # what the monitor runs at (the manifest says it)
    scenario = training_rates(task, running)
    directory = out_dir or models_dir(task_name, scenario.models)
    directory.mkdir(parents=True, exist_ok=True)

    demos = _successful(
        _demonstrate,
        [(scenario, task)],
        plan.kinesthetic_demos,
        plan.seed,
        0,
        workers,
        "demonstrations",
        progress,
    )
    records = [d["records"] for d in demos]
    dmps = fit_dmps(task, records)
    gmr_data: dict[str, list[dict]] = {s.id: [] for s in task.skills}
    for rec in records:
        for i, skill in enumerate(task.skills):
            gmr_data[skill.id].append(rec[i].features)
    autonomous = _successful(
        _autonomous,
        [(run, task, dmps) for run in autonomous_scenarios(task, scenario, plan.autonomous_runs)],
        plan.autonomous_runs,
        plan.seed,
        1,
        workers,
        "autonomous runs",
        progress,
    )
    for run in autonomous:
        for skill, feats in run["features"].items():
            gmr_data[skill].append(feats)
    alpha = DEFAULT_ALPHA if scenario.monitor.alpha is None else scenario.monitor.alpha
    gmr = fit_task_gmr(task, gmr_data, alpha=alpha, seed=plan.seed)
    provenance = {
        "task": task_name,
        "seed": plan.seed,
        "kinesthetic_demos": plan.kinesthetic_demos,
        "demo_attempts": int(max((d["attempt"] for d in demos), default=-1) + 1),
        "autonomous_runs": plan.autonomous_runs,
        "autonomous_variety": dict(plan.autonomous_variety),
        "monitor_hz": scenario.rates.monitor_hz,  # the ticks training recorded at
        "autonomous_attempts": int(max((r["attempt"] for r in autonomous), default=-1) + 1),
        "gmr_samples": {
            s: int(sum(len(next(iter(e.values()))) for e in eps)) for s, eps in gmr_data.items()
        },
        "gmr_thresholds": {s: m.threshold_report() for s, m in gmr.models.items()},
        "python": platform.python_version(),
        "numpy": np.__version__,
        "libraries": library_versions(),
    }
    save_dmps(directory / "dmps.json", dmps, provenance)
    save_gmr_expert(gmr, directory / "gmr.npz", provenance)
    write_manifest(task, running, directory)  # what a client's monitor needs to be fed
    log(
        f"DMPs and GMR from {plan.kinesthetic_demos} demonstrations "
        f"+ {plan.autonomous_runs} autonomous runs -> {directory}"
    )
    log(threshold_summary(provenance["gmr_thresholds"]))

    if vlm:
        provenance["vlm"] = _train_vlm_stage(
            task, dmps, gmr, workers, progress, directory, log, dataset
        )
        provenance["gmr_alpha"] = gmr.alpha  # chosen on the VLM's validation episodes
        provenance["gmr_alpha_normal"] = gmr.alpha_normal
        save_gmr_expert(gmr, directory / "gmr.npz", provenance)
        write_manifest(task, running, directory)
    elif (directory / "provenance.json").exists():  # keep the record of the VLM left in place
        previous = json.loads((directory / "provenance.json").read_text())
        if "vlm" in previous:
            provenance["vlm"] = previous["vlm"]
    provenance["wall_seconds"] = round(time.perf_counter() - t_start, 1)
    (directory / "provenance.json").write_text(json.dumps(provenance, indent=1, default=str))
    return TrainingReport(directory, provenance)


def threshold_summary(reports: Mapping[str, Mapping]) -> str:
    """One line on the GMR's thresholds: how many the paper's rule (the training maximum) set
    and how many the floor (``min_threshold``) raised."""
    total = floored = 0
    parts = []
    for skill, report in reports.items():
        for name, mod in report["modalities"].items():
            total += report["components"]
            floored += mod["set_by_floor"]
            parts.append(f"{skill}/{name} max {mod['training_max'][2]:.2f}")
    return (
        f"GMR thresholds: {total - floored} of {total} the training maximum (paper), "
        f"{floored} raised to the floor; " + ", ".join(parts)
    )


def gmr_calibration_summary(calibration: Mapping) -> str:
    """What :func:`_calibrate_gmr` decided, in one phrase."""
    c = calibration
    text = (
        f"alpha {c['alpha_fitted']:.2f} fitted, held-out ECE {c['ece_before']:.3f} -> "
        f"{c['ece_fitted']:.3f}: "
        + ("applied" if c["applied"] else f"not applied, alpha {c['alpha_before']:g} kept")
    )
    if "alpha_normal_fitted" in c:  # calibrations before 2026-12-22 have one alpha
        text += (
            f"; the normal side's alpha {c['alpha_normal_fitted']:.2f} fitted, ECE -> "
            f"{c['ece_alpha_normal_fitted']:.3f}: "
            + ("applied" if c["alpha_normal_applied"] else "not applied")
        )
    return text


def _calibrate_gmr(gmr: GMRExpert, rows: list[np.ndarray], before: float = DEFAULT_ALPHA) -> dict:
    """Fit the GMR's alpha on held-out ticks (the VLM's validation episodes) by the NLL of
    "the verdict is right", and set it on ``gmr`` only if it lowers their ECE (else ``before``
    stays); report both ECEs.

    Why the guard: eq. 5 maps the margin ``|epsilon - 1|`` monotonically to [0.5, 1), and the
    GMR's verdicts are not monotonically more often right with it (pouring's largest margins
    were right 63 % of the time). The NLL's alpha then trades one bin against another, and at
    1244424 it did so for the worse: pouring's 0.61 raised the ECE from 0.156 to 0.207, and,
    applied, made the VLM win eq. 8's vote nearly always: nominal test pours stopped 17 of 20
    times against 2 of 11 with alpha 2 (README, Generalisation).
    """
    data = np.concatenate(rows) if rows else np.zeros((0, 3))
    margin, verdict, truth = data[:, 0], data[:, 1] > 0.5, data[:, 2] > 0.5
    correct = verdict == truth
    fitted = fit_gmr_alpha(margin, correct)
    rel_before = reliability(gmr_confidence_of(margin, before), correct)
    rel_fitted = reliability(gmr_confidence_of(margin, fitted), correct)
    applied = rel_fitted["ece"] < rel_before["ece"]
    alpha = fitted if applied else before
    rel_alpha = rel_fitted if applied else rel_before
    # Then the normal side's own scale (eq. 5's alpha_n), by the NLL of the normal verdicts
    # alone, kept by the same guard: one alpha cannot fit both sides when the alarms' margins
    # are ten times the normal ones, and a normal verdict's confidence is capped at
    # sigma(-alpha) (0.88 at 2) however often it is right.
    normal = ~verdict
    normal_fitted = fit_gmr_alpha(margin[normal], correct[normal]) if normal.any() else alpha
    rel_normal = reliability(
        np.where(
            verdict, gmr_confidence_of(margin, alpha), gmr_confidence_of(margin, normal_fitted)
        ),
        correct,
    )
    normal_applied = bool(normal.any()) and rel_normal["ece"] < rel_alpha["ece"]
    gmr.alpha = float(alpha)
    gmr.alpha_normal = float(normal_fitted) if normal_applied else None
    ece_after = (rel_normal if normal_applied else rel_alpha)["ece"]
    return {
        "alpha": float(alpha),
        "alpha_before": float(before),
        "alpha_fitted": float(fitted),
        "applied": bool(applied),
        "alpha_normal": gmr.alpha_normal,
        "alpha_normal_fitted": float(normal_fitted),
        "alpha_normal_applied": normal_applied,
        "ece_alpha_normal_fitted": float(rel_normal["ece"]),
        "ticks": int(len(margin)),
        "verdicts_right": float(correct.mean()) if len(correct) else float("nan"),
        "ece_before": float(rel_before["ece"]),
        "ece_after": float(ece_after),  # the settings applied
        "ece_fitted": float(rel_fitted["ece"]),
        "reliability_before": rel_before,
        "reliability_after": rel_fitted,  # the fitted alpha's, applied or not
        "reliability_alpha_normal": rel_normal,  # with the normal side's fitted alpha
    }


def _vlm_expert_reliability(model, task: TaskDefinition, episodes: list[dict]) -> dict:
    """The VLM *expert's* confidence (eqs. 6-7 on g(s)) against whether its verdict is right
    (the frame's label outside g(s) = anomaly), on held-out frames: with the temperature, and
    with the temperature and the OOD weight; and the verdict's probability
    (:func:`detectors.vlm.verdict_probability`: eq. 6 without its ``1/|g|``), which is what
    a calibrated expert's confidence would be."""

    tables = expected_state_tables(task.skills)
    frames = np.concatenate([e["frames"] for e in episodes]) if episodes else None
    if frames is None or not len(frames):
        return {}
    texts = [t for e in episodes for t in e["texts"]]
    skills = [k for e in episodes for k in e["skills"]]
    progress = np.concatenate([e["progress"] for e in episodes])
    labels = np.concatenate([e["labels"] for e in episodes])
    probs = model.predict_proba_batch(frames, texts)
    ood = model.ood_ratio_batch(frames, texts)
    # The expert's weight (detectors.vlm) reads the skill execution's frames so far: one
    # execution per episode and skill, frames in order.
    execution = [(n, k) for n, e in enumerate(episodes) for k in e["skills"]]
    conf, conf_ood, verdict_p, in_transition, correct = [], [], [], [], []
    seen: dict[tuple, list[float]] = {}
    for p, k, s, y, r, x in zip(probs, skills, progress, labels, ood, execution, strict=True):
        expected = tables[k](float(s))
        anomaly, c = vlm_decision(p, expected, model.class_names)
        conf.append(c)
        verdict_p.append(verdict_probability(p, expected, model.class_names))
        in_transition.append(len(expected) > 1)
        if np.isnan(r):
            conf_ood.append(c)
        else:
            seen.setdefault(x, []).append(float(r))
            conf_ood.append(c * familiarity_weight(seen[x], model.ood_band))
        correct.append(anomaly == (model.class_names[int(y)] not in expected))
    rel = reliability(np.asarray(conf), np.asarray(correct))
    rel_ood = reliability(np.asarray(conf_ood), np.asarray(correct))
    rel_verdict = reliability(np.asarray(verdict_p), np.asarray(correct))
    return {
        "frames": int(len(conf)),
        "ece": rel["ece"],
        "reliability": rel,
        "ece_with_ood": rel_ood["ece"],
        "reliability_with_ood": rel_ood,
        "ece_verdict_probability": rel_verdict["ece"],
        "reliability_verdict_probability": rel_verdict,
        "transition_frames": int(sum(in_transition)),  # |g| = 2: eq. 6 halves C there
    }


def vlm_data_jobs(task: TaskDefinition, dmps: dict, gmr: GMRExpert | None) -> list[tuple]:
    """One :func:`_vlm_episode` job per VLM-data episode, in dataset order, each on its own
    training-stream seed ``(training.seed, 2, scenario index, episode)``."""
    camera_hz = task.training.vlm.camera_hz
    return [
        (scenario, task, dmps, (task.training.seed, 2, index, i), camera_hz, gmr)
        for index, (_, scenario, n) in enumerate(vlm_data_plan(task))
        for i in range(n)
    ]


def vlm_train_seed(task: TaskDefinition) -> int:
    """The VLM training's seed (its validation split among them), from the task's."""
    return task.training.seed % (2**31)


def _train_vlm_stage(
    task: TaskDefinition,
    dmps: dict,
    gmr: GMRExpert,
    workers: int,
    progress: bool,
    directory: Path,
    log: Callable[[str], None],
    dataset: Path | None = None,
) -> dict:

    plan = task.training.vlm
    jobs = vlm_data_jobs(task, dmps, gmr)
    counts = {}
    arm_visuals = set()  # what the frames show (RobotConfig.visual), over the task's scenarios
    for name, scenario, n in vlm_data_plan(task):
        counts[name] = n
        arm_visuals.add(_arm_visual(scenario))
    if dataset is not None and Path(dataset).exists():
        episodes = read_dataset(Path(dataset))
        log(f"VLM dataset read from {dataset} ({len(episodes)} episodes)")
    else:
        episodes = _map(_vlm_episode, jobs, workers, "VLM dataset", progress)
        if dataset is not None:
            write_dataset(Path(dataset), episodes)
    unlabelled = sum(int((e["labels"] == UNLABELLED).sum()) for e in episodes)
    episodes = [labelled(e) for e in episodes]
    frames = np.concatenate([e["frames"] for e in episodes])
    labels = np.concatenate([e["labels"] for e in episodes])
    texts = [t for e in episodes for t in e["texts"]]
    episode_ids = np.concatenate([np.full(len(e["labels"]), i) for i, e in enumerate(episodes)])
    label_counts = {c: int((labels == i).sum()) for i, c in enumerate(CLASS_NAMES)}
    log(
        f"VLM dataset: {len(labels)} frames from {len(episodes)} episodes {label_counts}, "
        f"{unlabelled} left out (a spill the frame does not show)"
    )
    torch.set_num_threads(max(1, workers))
    config = VLMTrainConfig(
        epochs=plan.epochs,
        time_limit_s=plan.time_limit_s,
        text_dropout=plan.text_dropout,
        pixel_density_components=plan.pixel_density_components,
        seed=vlm_train_seed(task),
        progress=progress,
    )
    provenance = {
        "episodes": counts,
        "frames": int(len(labels)),
        "labels": label_counts,
        "unlabelled_frames": unlabelled,
        "camera_hz": plan.camera_hz,
        "extra_views": asdict(plan.views),
        "text_dropout": plan.text_dropout,
        "arm_visual": ", ".join(sorted(arm_visuals)),
    }
    model, report = train_vlm(
        frames,
        texts,
        labels,
        episode_ids,
        config,
        vocab_descriptions=[
            text for s in task.skills for text in (s.description, *plan.paraphrases.get(s.id, ()))
        ],
        provenance={"task": task.name, **provenance},
    )
    val_episodes = set(report["val_episodes"])
    calibration = {
        "vlm": report.get("calibration"),
        "gmr": _calibrate_gmr(gmr, [e["gmr"] for i, e in enumerate(episodes) if i in val_episodes]),
        "vlm_expert": _vlm_expert_reliability(
            model, task, [e for i, e in enumerate(episodes) if i in val_episodes]
        ),
    }
    model.save(directory / "vlm.pt")
    summary = {k: report[k] for k in ("n_train", "n_val", "best_epoch", "val_acc", "stopped_by")}
    log(f"VLM: held-out accuracy {report['val_acc']:.3f} (best epoch {report['best_epoch']})")
    if calibration["vlm"]:
        c = calibration["vlm"]
        log(
            f"VLM: temperature {c['temperature']:.2f}, held-out ECE {c['ece_before']:.3f} -> "
            f"{c['ece_after']:.3f}"
        )
    g = calibration["gmr"]
    log(f"GMR: {gmr_calibration_summary(g)}")
    (directory / "calibration.json").write_text(json.dumps(calibration, indent=1) + "\n")
    # The learning curve, for whoever retrains (not a model file: nothing loads it).
    history = {k: report[k] for k in ("history", "best_epoch", "stopped_by", "val_confusion")}
    (directory / "vlm_training.json").write_text(json.dumps(history, indent=1) + "\n")
    if report["stopped_by"] == "time_limit":
        log(
            f"warning: the VLM's training hit its wall-time limit ({plan.time_limit_s:g} s) "
            f"after {report['epochs_run']} epochs; on a busier machine a retrain gives other "
            "weights. Train on an idle machine, or raise training.vlm.time_limit_s in "
            f"scenarios/tasks/{task.name}.yaml."
        )
    return {**provenance, **summary}
