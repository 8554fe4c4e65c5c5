"""``moe-demo replay EPISODE.npz``: the monitor run offline over a recorded episode.

A log written with frames (``moe-demo run`` does by default) holds every observation the
monitor saw: per tick the time, skill, progress and feature groups, the skills' descriptions,
and every frame with the tick it arrived at (and the time it was taken, if later); its
``meta`` names the monitor's settings and model directory. Replay rebuilds that monitor (the
same code path as the run), feeds it the same observations in order and compares every
decision with the logged one:

* ``moe/anomaly`` (filtered) and ``moe/raw`` exactly, the deciding expert exactly;
* every confidence (the MoE's and each expert's) within ``atol`` (default 1e-9).

With the models the run used, there are no mismatches (the VLM runs on one thread, as in the
run). With other models (``--models DIR``: a retrain, a changed expert) the report says
where the decisions differ and how the first alarm moved: a regression check.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demo.config.loader import from_dict
from demo.config.scenario import MonitorSettings
from demo.config.task import load_task
from demo.errors import UserError
from demo.run.models import load_models
from demo.run.recorder import executions
from demo.run.rollout import build_monitor
from detectors import Observation


@dataclass
class ReplayReport:
    """Where the replayed decisions differ from the logged ones."""

    log: str
    models: str
    ticks: int
    mismatches: dict[str, int] = field(default_factory=dict)  # per compared column
    first_mismatch_t: float | None = None
    logged_first_alarm_t: float | None = None
    replayed_first_alarm_t: float | None = None

    @property
    def total(self) -> int:
        return sum(self.mismatches.values())

    def text(self) -> str:
        lines = [
            f"{self.log}: {self.ticks} ticks replayed with the models in {self.models}",
            f"  first MoE alarm logged {_t(self.logged_first_alarm_t)}, "
            f"replayed {_t(self.replayed_first_alarm_t)}",
        ]
        if not self.total:
            lines.append("  0 mismatches: every logged decision reproduced")
            return "\n".join(lines)
        lines.append(f"  {self.total} mismatches, the first at t = {self.first_mismatch_t:.3f} s:")
        lines += [f"    {k}: {n} ticks" for k, n in self.mismatches.items() if n]
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {
            "log": self.log,
            "models": self.models,
            "ticks": self.ticks,
            "mismatches": self.mismatches,
            "total_mismatches": self.total,
            "first_mismatch_t": self.first_mismatch_t,
            "logged_first_alarm_t": self.logged_first_alarm_t,
            "replayed_first_alarm_t": self.replayed_first_alarm_t,
        }


def _t(value: float | None) -> str:
    return "never" if value is None else f"at {value:.3f} s"


def _read(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise UserError(f"{path}: no such episode log (moe-demo run writes them under out/)")
    log = dict(np.load(path, allow_pickle=False))
    missing = [k for k in ("meta", "frames", "frame_tick", "skill_names") if k not in log]
    if missing:
        raise UserError(
            f"{path}: a log without {', '.join(missing)} cannot be replayed; record it with "
            "`moe-demo run SCENARIO` (frames are logged by default) or `suite --log-frames`"
        )
    return log


def observations(log: dict[str, np.ndarray]):
    """The logged observations in tick order (what the monitor saw)."""
    names = [str(s) for s in log["skill_names"]]
    descriptions = [str(s) for s in log["skill_descriptions"]]
    groups = [k[len("feature/") :] for k in log if k.startswith("feature/")]
    off_groups = [k[len("off_course/") :] for k in log if k.startswith("off_course/")]
    frame_at = {int(tick): i for i, tick in enumerate(log["frame_tick"])}
    taken = log.get("frame_t")  # capture times, logged where frames arrived late
    poses = log.get("tcp_pose_base")  # (T, 7), NaN where a tick had none
    for i, t in enumerate(log["t"]):
        skill = int(log["skill"][i])
        frame = frame_t = None
        if i in frame_at:
            frame = log["frames"][frame_at[i]]
            if taken is not None and taken[frame_at[i]] != t:
                frame_t = float(taken[frame_at[i]])
        pose = None
        if poses is not None and np.isfinite(poses[i]).all():
            pose = (poses[i, :3], poses[i, 3:])
        yield Observation(
            t=float(t),
            skill=names[skill],
            description=descriptions[skill],
            progress=float(log["progress"][i]),
            features={g: log[f"feature/{g}"][i] for g in groups},
            frame=frame,
            off_course=tuple(g for g in off_groups if log[f"off_course/{g}"][i] > 0.5),
            frame_t=frame_t,
            tcp_pose_base=pose,
        )


def replay(path: str | Path, models_dir: str | Path | None = None, atol: float = 1e-9):
    """Replay one log through a monitor rebuilt from its settings; a :class:`ReplayReport`.

    Raises:
        UserError: No such log, or a log recorded without frames.
    """
    path = Path(path)
    log = _read(path)
    meta = json.loads(str(log["meta"]))
    task = load_task(meta["task"])
    directory = Path(models_dir or meta["models"])
    settings = from_dict(MonitorSettings, meta["monitor"], f"{path}: meta")
    models = load_models(
        task.name,
        directory,
        need_gmr="gmr" in settings.experts,
        need_vlm="vlm" in settings.experts,
    )
    monitor = build_monitor(settings, task, models)
    names = list(monitor.experts)
    columns = {
        "moe/anomaly": [],
        "moe/raw": [],
        "moe/expert": [],
        "moe/confidence": [],
        **{f"{n}/confidence": [] for n in names},
        **{f"{n}/anomaly": [] for n in names},
    }
    segments = executions(log)  # retries start executions of their own
    for i, obs in enumerate(observations(log)):
        if i == 0 or segments[i] != segments[i - 1]:
            monitor.reset(obs.skill)  # as the executor did
        d = monitor.step(obs)
        columns["moe/anomaly"].append(float(d.anomaly))
        columns["moe/raw"].append(float(d.raw))
        columns["moe/expert"].append(float(names.index(d.expert)) if d.expert in names else -1.0)
        columns["moe/confidence"].append(d.confidence)
        for n, out in d.experts.items():
            columns[f"{n}/confidence"].append(out.confidence)
            columns[f"{n}/anomaly"].append(float(out.anomaly))
    t = log["t"]
    report = ReplayReport(str(path), str(directory), len(t))
    first = np.zeros(len(t), bool)
    for key, values in columns.items():
        replayed, logged = np.asarray(values), log[key]
        exact = not key.endswith("/confidence")
        differ = (
            replayed != logged
            if exact
            else ~np.isclose(replayed, logged, rtol=0.0, atol=atol, equal_nan=True)
        )
        report.mismatches[key] = int(differ.sum())
        first |= differ
    if first.any():
        report.first_mismatch_t = float(t[np.argmax(first)])
    logged, replayed = log["moe/anomaly"] > 0.5, np.asarray(columns["moe/anomaly"]) > 0.5
    report.logged_first_alarm_t = float(t[np.argmax(logged)]) if logged.any() else None
    report.replayed_first_alarm_t = float(t[np.argmax(replayed)]) if replayed.any() else None
    return report
