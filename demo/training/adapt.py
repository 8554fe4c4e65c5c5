"""``moe-demo adapt TASK --scenario MY_SETUP.yaml --runs K --out DIR``: teach the monitor a
new setup from a few nominal executions of it.

1. K nominal executions of the scenario (its anomaly, if any, removed), open loop and
   unmonitored, on the adaptation seed stream (:func:`demo.config.seeds.adaptation_generator`:
   never a dev or test episode), at the rates training records at, camera frames kept. A run
   that does not finish the task is not nominal and is left out (and said).
2. The GMR of every skill fitted again on its taught executions (``taught.npz``) with the new
   ones added (:meth:`detectors.Monitor.adapt` does this step for a user's own recordings): the
   thresholds are again the largest training distances, now over the new setup's executions
   too, and the new setup's context (its bottle's weight) lies inside them. alpha stays the
   calibrated one.
3. The VLM's expected states g(s) widened where the runs' frames show a skill's class outside
   its interval, then its network fine-tuned on the frames, labelled by progress, where it
   still reads some of them anomalous with confidence (:mod:`detectors.vlm_adapt`); its
   densities stay the trained ones.
4. A model directory: the base directory's files, the refitted ``gmr.npz``, ``taught.npz``
   with the added executions, where g(s) was widened ``expected_states.json`` and a
   ``monitor.json`` that lists the widened g(s), and ``provenance.json`` with an
   ``adaptations`` entry (base models, scenario, runs and their seeds, what the VLM stage
   did). ``run``, ``suite`` and ``eval`` take it with
   ``--models DIR``.

What adaptation does not do: teach anomalies. The new setup's anomalies are detected by what
the models knew of the trained object's (an overshoot moves the pose off its course whatever
the bottle); the figures before and after are in docs/results.md.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from demo.config.scenario import Scenario, load_scenario_and_task
from demo.config.seeds import ADAPT_WORD, adaptation_generator
from demo.config.task import TaskDefinition
from demo.errors import UserError
from demo.parallel import parallel_map
from demo.run.models import TaskModels, load_models, models_dir
from demo.run.rollout import Harness, build_rollout
from demo.training.plan import training_scenario
from detectors import GMRExpert, VLMModel, save_gmr_expert
from detectors.manifest import MANIFEST_FILE, with_expected_states
from detectors.shipped import shipped_dir
from detectors.taught import (
    TAUGHT_FILE,
    TaughtData,
    load_taught,
    refit_with_taught,
    save_taught,
)
from detectors.vlm import ExpectedStates
from detectors.vlm_adapt import (
    EXPECTED_FILE,
    AdaptedVLM,
    RecordedFrames,
    adapt_vlm_model,
    save_expected_states,
)
from skills.executor import Tick
from skills.library import expected_state_tables

# The files of a model directory that adaptation copies as they are (the GMR's and the taught
# data are written anew; the VLM's too when it is adapted).
COPIED = ("dmps.json", "vlm.pt", "monitor.json", "calibration.json", "vlm_training.json")


@dataclass(frozen=True)
class NominalRun:
    """One adaptation run: per skill its monitor features, and the frames it saw.

    Attributes:
        run: Its index on the adaptation stream (or among the logs it was read from).
        success: It finished the task without harm (else it teaches nothing).
        features: Per skill id, feature group -> ``(T, d)``.
        frames: ``(N, H, W, 3)`` uint8 camera frames; ``frame_skill``, ``frame_progress`` and
            ``frame_text`` the skill, its progress and its description at each.
        why: Why it teaches nothing, where it is no success (else the generic words).
    """

    run: int
    success: bool
    features: dict[str, dict[str, np.ndarray]]
    frames: np.ndarray
    frame_skill: tuple[str, ...]
    frame_progress: np.ndarray
    frame_text: tuple[str, ...]
    why: str = ""


@dataclass(frozen=True)
class BaseModels:
    """The model directory an adaptation starts from: where it is, its models and the GMR's
    taught executions (which the refit keeps)."""

    directory: Path
    models: TaskModels
    taught: TaughtData


@dataclass(frozen=True)
class AdaptReport:
    """What an adaptation wrote and from what."""

    directory: Path
    runs: tuple[NominalRun, ...]
    provenance: dict


def nominal_runs(
    scenario: Scenario,
    task: TaskDefinition,
    models: TaskModels,
    runs: int,
    workers: int,
    progress: bool = True,
) -> list[NominalRun]:
    """``runs`` nominal executions of ``scenario`` on the adaptation stream (module step 1),
    its randomisation ranges spread over them (:func:`spread_runs`)."""
    nominal = training_scenario(task, replace(scenario, anomaly=None))
    jobs = [
        (varied, task, TaskModels(task.name, models.dmps), i)
        for i, varied in enumerate(spread_runs(nominal, runs))
    ]
    return list(parallel_map(_nominal_run, jobs, workers, "adaptation runs", progress))


def spread_runs(scenario: Scenario, runs: int) -> list[Scenario]:
    """``scenario`` once per run, each randomisation range ``[low, high]`` (a fill level, a
    friction) spread evenly over the runs from ``low`` to ``high`` (one run: the middle), so
    that the setup's extremes are taught, as training's autonomous runs spread their variety:
    the GMR's thresholds are the largest training distances, and five random draws from a fill
    range leave a sixth beyond them one time in six. The rest of the randomisation (placement,
    colours, noise) is drawn per run as always."""
    ranged = {
        f.name: getattr(scenario.randomisation, f.name)
        for f in fields(scenario.randomisation)
        if _is_range(getattr(scenario.randomisation, f.name))
    }
    out = []
    for i in range(runs):
        share = 0.5 if runs == 1 else i / (runs - 1)
        point = {k: (lo + (hi - lo) * share,) * 2 for k, (lo, hi) in ranged.items()}
        out.append(replace(scenario, randomisation=replace(scenario.randomisation, **point)))
    return out


def _is_range(value: object) -> bool:
    return (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        and value[0] != value[1]
    )


def _nominal_run(args: tuple) -> NominalRun:
    scenario, task, models, run = args
    features: dict[str, dict[str, list]] = {}
    frames, skills, progress, texts = [], [], [], []

    def keep(tick: Tick) -> None:
        if tick.phase != "skill":
            return
        per = features.setdefault(tick.skill, {})
        for name, value in tick.observation.features.items():
            per.setdefault(name, []).append(np.asarray(value, float))
        if tick.observation.frame is not None:
            frames.append(tick.observation.frame)
            skills.append(tick.skill)
            progress.append(tick.progress)
            texts.append(tick.observation.description)

    camera = None if scenario.camera is None else 1.0 / scenario.camera.rate_hz
    harness = Harness(
        rng=adaptation_generator(scenario.seed, run),
        monitor=False,
        record=False,
        camera_period=camera,
        hooks_post=(keep,),
    )
    with build_rollout(scenario, task, models, policy="none", harness=harness) as rollout:
        outcome = rollout.run()
        ok = outcome.status == "success" and rollout.world.success() and not rollout.world.harmed()
    shape = (0, 1, 1, 3) if not frames else np.shape(frames)
    return NominalRun(
        run,
        bool(ok),
        {s: {k: np.stack(v) for k, v in f.items()} for s, f in features.items()},
        np.asarray(frames, np.uint8).reshape(shape),
        tuple(skills),
        np.asarray(progress, float),
        tuple(texts),
    )


def adapt_task(
    task_name: str,
    scenario_path: str | Path,
    runs: int,
    out_dir: Path,
    workers: int = 2,
    progress: bool = True,
    log: Callable[[str], None] = print,
    models: str | None = None,
    keep_vlm: bool = False,
) -> AdaptReport:
    """Run the adaptation of the module docstring and write its model directory (``models``:
    the directory to adapt, default the scenario's; ``keep_vlm``: step 3 left out)."""
    t0 = time.perf_counter()
    scenario, task = load_scenario_and_task(scenario_path)
    if task is None or task.name != task_name:
        named = None if task is None else task.name
        raise UserError(
            f"{scenario_path}: the scenario's task is {named!r}, not {task_name!r}; adapt the "
            "task the scenario runs"
        )
    base = load_base(task, models or scenario.models)
    done = nominal_runs(scenario, task, base.models, runs, workers, progress)
    source = {
        "scenario": str(scenario_path),
        "seed": scenario.seed,
        "stream_word": ADAPT_WORD,
    }
    return teach(task, base, done, source, Path(out_dir), log, t0, keep_vlm)


def teach(
    task: TaskDefinition,
    base: BaseModels,
    done: Sequence[NominalRun],
    source: Mapping,
    out_dir: Path,
    log: Callable[[str], None] = print,
    t0: float | None = None,
    keep_vlm: bool = False,
) -> AdaptReport:
    """Module steps 2-4 on ``done``, the nominal runs (simulated, or read from an executor's
    logs), and the directory written; ``source`` says in the provenance where they came from
    (``scenario`` names them in the messages). ``keep_vlm`` leaves the VLM as it is, for a
    change that only the GMR's sensors see (a wrist's error)."""
    t0 = time.perf_counter() if t0 is None else t0
    base_dir, models, taught = base.directory, base.models, base.taught
    good = [r for r in done if r.success]
    for r in done:
        if not r.success:
            why = r.why or "did not finish the task nominally"
            log(f"adaptation run {r.run} {why}: left out")
    if not good:
        raise UserError(
            f"{source['scenario']}: none of the {len(done)} adaptation runs finished the task "
            "nominally; a setup the DMPs cannot perform is not one to teach the monitor"
        )
    added = {s: [r.features[s] for r in good if s in r.features] for s in models.gmr.models}
    gmr = refit_with_taught(models.gmr, taught, added, seed=task.training.seed)
    base_expected = models.expected or expected_state_tables(task.skills)
    if keep_vlm:
        vlm = AdaptedVLM(models.vlm, dict(base_expected), {"kept": True})
        log("VLM: kept as it is")
    else:
        vlm = adapt_vlm(models.vlm, base_expected, good, seed=task.training.seed)
        log(_vlm_line(vlm.report))
    vlm_entry = vlm.report
    entry = {
        "base_models": _named(base_dir),
        **source,
        "runs": [r.run for r in good],
        "runs_left_out": [r.run for r in done if not r.success],
        "vlm": vlm_entry,
    }
    _write_directory(base_dir, out_dir, gmr, taught.with_executions(added, entry))
    if vlm.model is not models.vlm:
        vlm.model.save(out_dir / "vlm.pt")
    if vlm.expected != expected_state_tables(task.skills):  # this or an earlier widening
        _write_expected_states(out_dir, vlm.expected, entry)
    provenance = _provenance(base_dir, entry, time.perf_counter() - t0)
    (out_dir / "provenance.json").write_text(json.dumps(provenance, indent=1, default=str))
    log(
        f"adapted {task.name} to {source['scenario']} from {len(good)} nominal runs "
        f"-> {out_dir} in {provenance['adaptations'][-1]['wall_seconds']:.0f} s"
    )
    return AdaptReport(out_dir, tuple(done), provenance)


def load_base(task: TaskDefinition, models: str | None) -> BaseModels:
    """The model directory ``models`` names (a scenario's ``models`` key; empty or None: the
    shipped ``models/TASK``), with the taught executions every adaptation refits on.

    Raises:
        MissingModelsError: The directory lacks the models.
        UserError: It has no ``taught.npz`` (the message names the command).
    """
    directory = models_dir(task.name, models or "")
    loaded = load_models(task.name, directory)
    taught_path = directory / TAUGHT_FILE
    if not taught_path.exists():
        raise UserError(
            f"{directory} has no {TAUGHT_FILE} (the GMR's taught executions); write it with "
            f"`moe-demo train {task.name} --taught-only`"
        )
    taught = load_taught(taught_path, rebuild_hint=f"moe-demo train {task.name} --taught-only")
    return BaseModels(directory, loaded, taught)


def adapt_vlm(
    model: VLMModel,
    expected: Mapping[str, ExpectedStates],
    runs: Sequence[NominalRun],
    seed: int,
) -> AdaptedVLM:
    """Module step 3 on the runs' frames (:func:`detectors.vlm_adapt.adapt_vlm_model`)."""
    frames = np.concatenate([r.frames for r in runs]) if runs else np.zeros((0, 1, 1, 3))
    return adapt_vlm_model(
        model,
        RecordedFrames(
            frames,
            tuple(t for r in runs for t in r.frame_text),
            tuple(k for r in runs for k in r.frame_skill),
            np.concatenate([r.frame_progress for r in runs]) if runs else np.zeros(0),
        ),
        expected,
        seed=seed,
    )


def _vlm_line(entry: Mapping) -> str:
    line = (
        f"VLM: {100 * entry['confident_false_alarms_before']:.1f} % of {entry['frames']} frames "
        "read anomalous with confidence"
    )
    for w in entry["expected_states_widened"]:
        line += f"; {w['skill']} expects {w['class']} over {w['from']:.2f}-{w['to']:.2f} too"
    if entry["expected_states_widened"]:
        line += f" ({100 * entry['confident_false_alarms_widened']:.1f} %)"
    if not entry["fine_tuned"]:
        return line + "; network kept"
    after = f"{100 * entry['confident_false_alarms_after']:.1f} %"
    return line + f"; fine-tuned on the {entry['frames_used']} labelled by progress: {after}"


def _write_expected_states(out: Path, tables: Mapping[str, ExpectedStates], entry: Mapping) -> None:
    """The widened g(s): ``expected_states.json`` for the run commands and the directory's
    ``monitor.json`` (copied from the base) listing them for :meth:`Monitor.from_directory`."""
    save_expected_states(tables, out / EXPECTED_FILE, {"adaptation": entry["scenario"]})
    manifest = out / MANIFEST_FILE
    if manifest.exists():
        data = json.loads(manifest.read_text())
        data["skills"] = with_expected_states(data["skills"], tables)
        manifest.write_text(json.dumps(data, indent=1))


def _write_directory(base: Path, out: Path, gmr: GMRExpert, taught: TaughtData) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if out.resolve() != base.resolve():
        for name in COPIED:
            if (base / name).exists():
                shutil.copy2(base / name, out / name)
    save_gmr_expert(gmr, out / "gmr.npz", {"adapted_from": _named(base)})
    save_taught(taught, out / TAUGHT_FILE)


def _named(directory: Path) -> str:
    """A model directory as the provenance names it: a shipped one as ``models/NAME`` (the
    same on every machine), any other by its path."""
    try:
        inside = directory.resolve().relative_to(shipped_dir("models").resolve())
    except ValueError:
        return str(directory)
    return f"models/{inside.as_posix()}"


def _provenance(base: Path, entry: dict, wall: float) -> dict:
    path = base / "provenance.json"
    provenance = json.loads(path.read_text()) if path.exists() else {}
    provenance["adaptations"] = [
        *provenance.get("adaptations", []),
        entry | {"wall_seconds": round(wall, 1)},
    ]
    return provenance
