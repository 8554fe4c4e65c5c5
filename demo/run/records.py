"""Typed episode records: what one run of an episode produced, and the suite's JSON lines.

One module writes and reads them, so a renamed field is a changed format version, not a silent
``KeyError`` in a summary. A record is self-describing: it carries the harm figures its world
declared (name, unit, limit, how to aggregate), so summaries, tables and plots need no
task-specific keys and a third task plugs in without touching ``demo/``.

A suite's results file holds one :class:`JobRecord` per line: the job's identity (scenario
file, episode, requested policy) and either the :class:`EpisodePair` it produced or the error
it crashed with.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from demo.errors import UserError
from robots.task_world import HarmFigure

RECORD_FORMAT = "moe-demo/episode-record"
RECORD_VERSION = 2  # 2: records name their seed split (version 1 lines read as dev)
OUTCOMES = ("success", "aborted_after_retries", "failed")  # EpisodeRecord.outcome, in order


class RecordFormatError(UserError):
    """A results line of another format or version; the message says how to remake it."""


@dataclass
class EpisodeRecord:
    """One run of one episode (closed loop, or its open-loop twin with policy ``none``).

    Times are s since the episode began; ``first_alarm_t`` holds each method's first filtered
    alarm (None: never); ``harm`` the world's harm figures (and any extra values it reports),
    ``harm_figures`` their declarations; ``reaction_t`` the supervisor's first reaction;
    ``retries`` the skill retries of the ``recover`` policy (0 under any other).
    """

    scenario: str
    task: str
    world: str
    anomaly: str
    episode: int
    seed: int
    split: str
    policy: str
    status: str
    reason: str
    reaction_t: float | None
    anomalous: bool
    gt_onset_t: float | None
    first_alarm_t: dict[str, float | None]
    false_alarm: bool
    harm: dict[str, float]
    harm_figures: tuple[HarmFigure, ...]
    harmed: bool
    success: bool
    hazard_end_t: float | None
    sim_seconds: float
    wall_seconds: float
    log: str | None = None
    retries: int = 0
    reaction_expert: str | None = None  # the expert whose decision the first reaction followed
    harm_onset_t: float | None = None  # s, the first tick at which the run was harmed
    # What was new to the monitor when the first reaction was a stop on an unfamiliar setup
    # (detectors.competence), not an anomaly; None otherwise.
    unfamiliar: str | None = None
    # The failing sensors when the first reaction was a stop on them; None otherwise.
    sensor_fault: str | None = None
    # The scenario's sensor faults as drawn (robots.faults): type, sensor, start and end (s).
    faults: tuple[dict[str, Any], ...] = ()
    # Per sensor the monitor named failing, the ticks (s) at which each of its reports began.
    fault_reports: dict[str, list[float]] = field(default_factory=dict)

    @property
    def outcome(self) -> str:
        """``success`` (the task done: the world's criterion and every skill finished),
        ``aborted_after_retries`` (the recover policy gave up, at its safe pose) or ``failed``
        (anything else: halted, timed out, diverged, or finished without the task done)."""
        if self.success:
            return "success"
        return "aborted_after_retries" if self.status == "aborted" else "failed"

    @property
    def hazard_stop_s(self) -> float | None:
        """s from the supervisor's first reaction to the hazard's end (pouring: the last
        outflow), for a run that reacted while the hazard acted and did not retry (a retried
        run's last outflow is the retry's, not the hazard's); else None."""
        reaction, end = self.reaction_t, self.hazard_end_t
        if self.retries or reaction is None or end is None or end < reaction:
            return None
        return end - reaction

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["harm_figures"] = [asdict(f) for f in self.harm_figures]
        data["outcome"] = self.outcome  # derived; written for readers of the JSON
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EpisodeRecord:
        # version 1 had no split (every run was on dev seeds); before recover, no retries;
        # records written before competence have no unfamiliar stops
        defaults = {"split": "dev", "retries": 0, "reaction_expert": None, "harm_onset_t": None}
        data = defaults | {"unfamiliar": None, "sensor_fault": None} | data
        data = {"faults": (), "fault_reports": {}} | data
        names = {f.name for f in fields(cls)}
        missing = sorted(names - set(data))
        if missing:
            raise RecordFormatError(f"episode record lacks {', '.join(missing)}")
        values = {k: data[k] for k in names}
        values["harm_figures"] = tuple(HarmFigure(**f) for f in data["harm_figures"])
        values["faults"] = tuple(dict(f) for f in data["faults"])
        return cls(**values)


@dataclass(frozen=True)
class PointOfNoReturn:
    """A harm-bound pair's point of no return (``suite --ponr``): the latest
    decision time (s) whose reaction still prevents the twin's harm (None: not even a decision
    at t = 0 does), and the closed run's margin, that time minus its first reaction (s;
    positive: it decided in time with that much to spare; None if it never reacted)."""

    point_of_no_return_t: float | None
    margin_s: float | None
    simulations: int
    search: str | None = None  # "scan" (exact) or "bisection" (assumes monotone prevention)


@dataclass
class EpisodePair:
    """One episode closed loop and its open-loop twin (the same run when the policy is none)."""

    closed: EpisodeRecord
    open: EpisodeRecord
    oracle: EpisodeRecord | None = None  # the same episode closed loop with the oracle expert
    ponr: PointOfNoReturn | None = None

    @property
    def policy(self) -> str:
        return self.closed.policy

    @property
    def twin_is_separate(self) -> bool:
        """False when the closed run is itself open loop (policy none): one run, not two."""
        return self.closed.policy != "none"

    def to_json(self) -> dict[str, Any]:
        data = {"closed": self.closed.to_json(), "open": self.open.to_json()}
        if self.oracle is not None:
            data["oracle"] = self.oracle.to_json()
        if self.ponr is not None:
            data["ponr"] = asdict(self.ponr)
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EpisodePair:
        oracle = EpisodeRecord.from_json(data["oracle"]) if data.get("oracle") else None
        ponr = PointOfNoReturn(**data["ponr"]) if data.get("ponr") else None
        return cls(
            EpisodeRecord.from_json(data["closed"]),
            EpisodeRecord.from_json(data["open"]),
            oracle,
            ponr,
        )


@dataclass
class JobRecord:
    """One line of a suite's results file: a finished (or crashed) episode job."""

    scenario: str
    scenario_path: str
    episode: int
    requested_policy: str | None
    job_wall_seconds: float
    pair: EpisodePair | None = None
    split: str = "dev"
    overrides: dict = field(default_factory=dict)  # a sweep's grid point, by dotted key
    error: str | None = None
    traceback: str | None = None
    format: str = field(default=RECORD_FORMAT)
    format_version: int = field(default=RECORD_VERSION)

    @property
    def crashed(self) -> bool:
        return self.pair is None

    @property
    def key(self) -> tuple:
        """What identifies the job (for ``--resume``): scenario file, episode, policy, split
        and grid point."""
        return (
            self.scenario_path,
            self.episode,
            self.requested_policy,
            self.split,
            overrides_key(self.overrides),
        )

    def to_json(self) -> dict[str, Any]:
        data = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "pair"}
        data["status"] = "crashed" if self.pair is None else self.pair.closed.status
        if self.pair is not None:
            data.update(self.pair.to_json())
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any], source: str = "results") -> JobRecord:
        readable = data.get("format_version") in (1, RECORD_VERSION)
        if data.get("format") != RECORD_FORMAT or not readable:
            raise RecordFormatError(
                f"{source}: a line of format {data.get('format')!r} version "
                f"{data.get('format_version')!r}, not {RECORD_FORMAT!r} version "
                f"{RECORD_VERSION}; rerun the suite into a new --results file"
            )
        pair = EpisodePair.from_json(data) if "closed" in data else None
        return cls(
            scenario=data["scenario"],
            scenario_path=data["scenario_path"],
            episode=data["episode"],
            requested_policy=data["requested_policy"],
            job_wall_seconds=data["job_wall_seconds"],
            pair=pair,
            split=data.get("split", "dev"),
            overrides=data.get("overrides", {}),
            error=data.get("error"),
            traceback=data.get("traceback"),
        )


def overrides_key(overrides: dict) -> str:
    """A sweep's grid point as a canonical string (``--resume`` compares these)."""
    return json.dumps(sorted([k, v] for k, v in overrides.items()))


def grid_point_order(overrides: dict) -> tuple:
    """A sort key for sweep grid points: by key, then numbers by value (window 2 before 16),
    anything else by its text."""

    def value(v: object) -> tuple:
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        return (0, float(v), "") if number else (1, 0.0, json.dumps(v, default=str))

    return tuple((k, value(v)) for k, v in sorted(overrides.items()))


def append_record(path: Path, record: JobRecord) -> None:
    """Append one line and flush it, so an interrupted suite keeps every finished job."""
    with path.open("a") as fh:
        fh.write(json.dumps(record.to_json(), default=str) + "\n")
        fh.flush()


def read_records(path: Path) -> Iterator[JobRecord]:
    """Every complete line of a results file (a line cut by an interruption is skipped)."""
    for number, line in enumerate(path.read_text().splitlines(), 1):
        try:
            data = json.loads(line)
        except ValueError:
            continue
        yield JobRecord.from_json(data, f"{path}:{number}")
