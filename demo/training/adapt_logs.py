"""``moe-demo adapt TASK --logs LOGS --out DIR``: teach the monitor from episodes another
executor recorded: a user's own policy in the Gymnasium environment (``RecordEpisodes``
logs), or ``moe-demo run`` logs of a setup the simulator cannot make.

Each log is one episode as :mod:`demo.run.recorder` writes it. It teaches what
``moe-demo adapt --scenario`` teaches from a simulated run (:mod:`demo.training.adapt`): per
skill the monitor features of its ticks in the ``skill`` phase, and the frames the monitor saw
in them with the skill's description and its progress at the tick each arrived. Only a nominal
episode teaches, and from a log that is decided from the simulator's record of it, never from
the monitor's verdicts: every skill of the task ran, nothing harmed, no anomaly was present
(``ground_truth`` 0 throughout) and no supervisor acted (no reaction or recovery phase); a log
that fails one is left out, with its reason. Frames are needed for the VLM's stage: record
with frames (``RecordEpisodes(log_frames=True)``, ``moe-demo run`` by default); a log
without any teaches the GMR alone.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from demo.config.task import TaskDefinition, load_task
from demo.errors import UserError
from demo.run.recorder import PHASES, executions
from demo.training.adapt import AdaptReport, NominalRun, load_base, teach

SKILL_PHASE = PHASES.index("skill")
ACTING_PHASES = tuple(PHASES.index(p) for p in ("reaction", "recovery"))


def log_files(paths: Sequence[str | Path]) -> list[Path]:
    """The ``.npz`` logs named: files as given, directories searched (sorted, recursively).

    Raises:
        UserError: A path that does not exist, or no log at all.
    """
    found: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found += sorted(path.rglob("*.npz"))
        elif path.is_file():
            found.append(path)
        else:
            raise UserError(f"{path}: no such episode log or directory of logs")
    if not found:
        raise UserError(
            f"no episode logs (.npz) in {', '.join(map(str, paths))}: record them with "
            "RecordEpisodes(log_dir=...) or `moe-demo run SCENARIO --policy none`"
        )
    return found


def run_from_log(path: Path, task: TaskDefinition, index: int) -> NominalRun:
    """One recorded episode as an adaptation run (the module docstring's rules).

    Raises:
        UserError: Not a readable episode log, or a log of another task.
    """
    log = _read(path)
    names = [str(s) for s in log["skill_names"]]
    if names != [s.id for s in task.skills]:
        raise UserError(
            f"{path}: a log of the skills {names}, not of task {task.name!r} "
            f"({[s.id for s in task.skills]}); adapt the task the episodes ran"
        )
    why = _not_nominal(log, names)
    skill, phase = log["skill"].astype(int), log["phase"].astype(int)
    in_skill = phase == SKILL_PHASE
    groups = [k[len("feature/") :] for k in log if k.startswith("feature/")]
    features = {
        names[s]: {
            g: np.asarray(log[f"feature/{g}"][in_skill & (skill == s)], float) for g in groups
        }
        for s in sorted(set(skill[in_skill]))
    }
    frames, frame_skill, frame_progress, frame_text = _frames(log, names, in_skill)
    return NominalRun(
        index,
        why is None,
        features,
        frames,
        frame_skill,
        frame_progress,
        frame_text,
        why=f"({path}) {why}" if why else "",
    )


def adapt_from_logs(
    task_name: str,
    paths: Sequence[str | Path],
    out_dir: Path,
    models: str | None = None,
    log: Callable[[str], None] = print,
    keep_vlm: bool = False,
) -> AdaptReport:
    """Teach ``task_name``'s models (``models``, default the shipped ones) the episodes in
    ``paths`` and write the adapted directory (:func:`demo.training.adapt.teach`; ``keep_vlm``
    leaves the VLM as it is)."""
    t0 = time.perf_counter()
    task = load_task(task_name)
    base = load_base(task, models)
    files = log_files(paths)
    done = [run_from_log(path, task, i) for i, path in enumerate(files)]
    source = {"scenario": "recorded episodes", "logs": [str(p.resolve()) for p in files]}
    return teach(task, base, done, source, Path(out_dir), log, t0, keep_vlm)


def _read(path: Path) -> dict[str, np.ndarray]:
    try:
        log = dict(np.load(path, allow_pickle=False))
    except (OSError, ValueError) as err:
        raise UserError(f"{path}: not an episode log ({err})") from None
    missing = [
        k
        for k in ("t", "skill", "phase", "progress", "ground_truth", "harmed", "skill_names")
        if k not in log
    ]
    if missing:
        raise UserError(
            f"{path}: not an episode log of this project (no {', '.join(missing)}); record "
            "episodes with RecordEpisodes or `moe-demo run`"
        )
    return log


def _not_nominal(log: dict[str, np.ndarray], names: list[str]) -> str | None:
    """Why a log teaches nothing (None: it is a nominal episode)."""
    t = log["t"]
    if (hit := np.flatnonzero(log["harmed"] > 0.5)).size:
        return f"harmed at {t[hit[0]]:.2f} s"
    if (hit := np.flatnonzero(log["ground_truth"] > 0.5)).size:
        return f"an anomaly from {t[hit[0]]:.2f} s"
    if (hit := np.flatnonzero(np.isin(log["phase"].astype(int), ACTING_PHASES))).size:
        return f"the supervisor acted at {t[hit[0]]:.2f} s"
    ran = set(log["skill"][log["phase"].astype(int) == SKILL_PHASE].astype(int))
    if missing := [n for i, n in enumerate(names) if i not in ran]:
        return f"it ended before {', '.join(missing)} ran"
    if len(set(executions(log).tolist())) != len(names):
        return "a skill ran more than once"
    return None


def _frames(log: dict[str, np.ndarray], names: list[str], in_skill: np.ndarray):
    """The frames that arrived at skill-phase ticks, with their skill, progress and text."""
    descriptions = [str(s) for s in log.get("skill_descriptions", names)]
    if "frames" not in log or len(log["frames"]) == 0:
        return np.zeros((0, 1, 1, 3), np.uint8), (), np.zeros(0), ()
    ticks = np.asarray(log["frame_tick"], int)
    kept = in_skill[ticks]
    ticks = ticks[kept]
    skills = log["skill"][ticks].astype(int)
    return (
        np.asarray(log["frames"][kept], np.uint8),
        tuple(names[s] for s in skills),
        np.asarray(log["progress"][ticks], float),
        tuple(descriptions[s] for s in skills),
    )
