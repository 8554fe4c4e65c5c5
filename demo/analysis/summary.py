"""The summary of a scenario's episode pairs: prevention, false alarms, delays, outcomes, harm.

Each pair is an episode run closed loop beside its open-loop twin (:mod:`demo.run.runner`).
Definitions (docs/design.md, "Metrics"):

* ``anomalous``: the open-loop twin's ground truth marks an anomaly at some tick;
* ``harm_bound``: the twin caused harm (a harm figure of its world past its limit: spilled,
  or a force past the damage limit);
* ``prevented``: harm-bound pairs whose closed-loop run caused none; rate over harm-bound;
* ``false_alarms``: pairs whose twin is not anomalous but whose closed-loop supervisor acted
  on an anomaly (under ``recover`` the run may still finish the task); rate over the
  non-anomalous pairs;
* ``unfamiliar_stops``: pairs whose closed-loop supervisor stopped on an unfamiliar setup
  (:mod:`detectors.competence`: the monitor was never taught the object or scene), counted
  apart from false alarms and from anomalies; ``unfamiliar_stop`` the rate over the
  non-anomalous pairs, ``unfamiliar_causes`` how often each expert's part was the cause;
* ``reflexes``: runs a reflex stopped (a joint past the Panda's limits, counted as harm),
  open-loop twins and closed loop;
* ``faults``: with sensor faults drawn, or a sensor named failing, how the monitor met them
  (:mod:`demo.analysis.fault_figures`); a stop on failing sensors is not a false alarm;
* ``detection_delay_s``: per method, the mean over anomalous twins of (first filtered alarm -
  ground-truth onset), negative when early; ``detection_delay`` their median, quartiles and
  range; ``missed`` counts anomalous twins never flagged;
* every rate also as a :class:`~demo.analysis.stats.Rate`: k of n with its 95 % Wilson
  interval; ``nominal_success`` is the closed-loop task success over the non-anomalous pairs;
* ``harm``: per harm figure the world declares, its sum (amounts) or maximum (peaks) over the
  open-loop and the closed-loop runs;
* with oracle runs (``suite --oracle-latency``): ``oracle_prevention``, what the oracle
  alone prevented of the harm-bound pairs, and ``moe_vs_oracle``, the MoE's prevented count
  over the oracle's;
* with points of no return (``suite --ponr``): ``no_return_after_onset_s``, over the
  harm-bound pairs, the time from the ground-truth onset to the point of no return (what an
  oracle may be late by), and ``moe_margin_s``, the point of no return minus the closed run's
  first reaction (median, quartiles, range);
* ``hazard_stop_s``: over closed-loop runs that reacted while the hazard was active (pouring:
  the bottle pouring) and did not retry, the time from the supervisor's decision to the
  hazard's end (the last outflow): mean, max, count;
* task outcomes: ``task_success`` (closed loop) beside ``open_task_success`` (the twins),
  ``outcomes`` (closed runs by :attr:`demo.run.records.EpisodeRecord.outcome`), ``retries`` (the
  recover policy's: total, most in one run), and ``recovery_time_s``: over closed runs that
  reacted and still succeeded, their episode time minus their twin's (the same episode run
  through without stopping), i.e. what a recovery cost in time (median, quartiles, range).

:meth:`ScenarioSummary.to_json` writes the summary as the JSON object that ``--json`` prints
(rates as ``{"k", "n", "rate", "ci95"}`` under ``*_ci`` keys).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from demo.analysis.fault_figures import FaultFigures, fault_figures
from demo.analysis.stats import Rate, Spread, rate_json, spread, wilson
from demo.run.episode import METHODS
from demo.run.records import OUTCOMES, EpisodePair, JobRecord, grid_point_order, overrides_key


@dataclass(frozen=True)
class HarmTotal:
    """One harm figure over a scenario's runs: its aggregate open loop and closed loop."""

    unit: str
    limit: float
    aggregate: str  # "sum" (amounts, e.g. ml spilled) or "max" (peaks, e.g. N)
    open: float
    closed: float

    def text(self) -> str:
        """``"5737 / 0 ml"``: open-loop and closed-loop aggregate with the unit."""
        return f"{self.open:.0f} / {self.closed:.0f} {self.unit}"


@dataclass(frozen=True)
class HazardStop:
    """Decision-to-hazard-end times (s) of the closed runs that have one."""

    mean: float
    max: float
    n: int


@dataclass(frozen=True)
class Retries:
    """The recover policy's skill retries: in all runs, and the most in one run."""

    total: int
    max: int


@dataclass(frozen=True)
class ScenarioSummary:
    """A scenario's figures over its episode pairs (definitions in the module docstring)."""

    scenario: str
    policy: str | None
    episodes: int
    anomalous: int
    harm_bound: int
    prevented: int
    false_alarms: int
    detection_delay_s: Mapping[str, float | None]
    detection_delay: Mapping[str, Spread | None]
    missed: Mapping[str, int]
    prevention: Rate | None
    false_alarm: Rate | None
    task_success: Rate | None
    nominal_success: Rate | None
    open_task_success: Rate | None
    outcomes: Mapping[str, int]
    retries: Retries
    recovery_time_s: Spread | None
    harm: Mapping[str, HarmTotal]
    hazard_stop_s: HazardStop | None
    diverged: int
    sim_seconds: float
    wall_seconds: float
    oracle_prevention: Rate | None = None  # with oracle runs only
    moe_vs_oracle: float | None = None
    no_return_after_onset_s: Spread | None = None  # with points of no return only
    moe_margin_s: Spread | None = None
    unpreventable: int | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)  # a sweep's grid point
    crashed: int | None = None  # a suite row's jobs that raised (counted, not summarised)
    unfamiliar_stops: int = 0
    unfamiliar_stop: Rate | None = None
    unfamiliar_causes: Mapping[str, int] = field(default_factory=dict)
    faults: FaultFigures | None = None
    reflexes: tuple[int, int] = (0, 0)  # runs a reflex stopped: open-loop twins, closed loop

    @property
    def prevention_rate(self) -> float | None:
        return None if self.prevention is None else self.prevention.value

    @property
    def false_alarm_rate(self) -> float | None:
        return None if self.false_alarm is None else self.false_alarm.value

    @property
    def task_success_rate(self) -> float | None:
        return None if self.task_success is None else self.task_success.value

    @property
    def has_oracle(self) -> bool:
        """Whether oracle runs were judged (``suite --oracle-latency``)."""
        return self.oracle_prevention is not None

    @property
    def has_ponr(self) -> bool:
        """Whether points of no return were found (``suite --ponr``)."""
        return self.unpreventable is not None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "policy": self.policy,
            "episodes": self.episodes,
            "anomalous": self.anomalous,
            "harm_bound": self.harm_bound,
            "prevented": self.prevented,
            "prevention_rate": self.prevention_rate,
            "false_alarms": self.false_alarms,
            "false_alarm_rate": self.false_alarm_rate,
            "unfamiliar_stops": self.unfamiliar_stops,
            "unfamiliar_stop_ci": rate_json(self.unfamiliar_stop),
            "unfamiliar_causes": dict(self.unfamiliar_causes),
            "detection_delay_s": dict(self.detection_delay_s),
            "detection_delay": dict(self.detection_delay),
            "missed": dict(self.missed),
            "task_success_rate": self.task_success_rate,
            "prevention_ci": rate_json(self.prevention),
        }
        if self.has_oracle:
            out["oracle_prevention_ci"] = rate_json(self.oracle_prevention)
            out["moe_vs_oracle"] = self.moe_vs_oracle
        if self.has_ponr:
            out["no_return_after_onset_s"] = self.no_return_after_onset_s
            out["moe_margin_s"] = self.moe_margin_s
            out["unpreventable"] = self.unpreventable
        out |= {
            "false_alarm_ci": rate_json(self.false_alarm),
            "task_success_ci": rate_json(self.task_success),
            "nominal_success_ci": rate_json(self.nominal_success),
            "open_task_success_ci": rate_json(self.open_task_success),
            "outcomes": dict(self.outcomes),
            "retries": {"total": self.retries.total, "max": self.retries.max},
            "recovery_time_s": self.recovery_time_s,
            "harm": {name: vars(h).copy() for name, h in self.harm.items()},
            "hazard_stop_s": _hazard_json(self.hazard_stop_s),
            "diverged": self.diverged,
            "reflexes": {"open": self.reflexes[0], "closed": self.reflexes[1]},
            "sim_seconds": self.sim_seconds,
            "wall_seconds": self.wall_seconds,
        }
        if self.faults is not None:
            out["faults"] = self.faults.to_json()
        if self.overrides:
            out["overrides"] = dict(self.overrides)
        if self.crashed is not None:
            out["crashed"] = self.crashed
        return out


def _causes(pairs: Sequence[EpisodePair]) -> dict[str, int]:
    """How often each expert's part (``"gmr weight"``, ``"vlm scene"``) caused an unfamiliar
    stop: the first words of each cause in the record's ``unfamiliar`` text."""
    counts: dict[str, int] = {}
    for p in pairs:
        for cause in p.closed.unfamiliar.split("; "):
            key = " ".join(cause.split(" ")[:2])
            counts[key] = counts.get(key, 0) + 1
    return dict(sorted(counts.items()))


def _hazard_json(stop: HazardStop | None) -> dict | None:
    return None if stop is None else vars(stop).copy()


def _harm(pairs: Sequence[EpisodePair]) -> dict[str, HarmTotal]:
    """Per declared harm figure: its unit, limit, and its aggregate over open and closed runs."""
    out = {}
    for figure in pairs[0].open.harm_figures if pairs else ():
        total = sum if figure.aggregate == "sum" else (lambda v: max(v, default=0.0))
        out[figure.name] = HarmTotal(
            unit=figure.unit,
            limit=figure.limit,
            aggregate=figure.aggregate,
            open=float(total(p.open.harm.get(figure.name, 0.0) for p in pairs)),
            closed=float(total(p.closed.harm.get(figure.name, 0.0) for p in pairs)),
        )
    return out


def _hazard_stop_s(pairs: Sequence[EpisodePair]) -> HazardStop | None:
    """Decision-to-hazard-end times of the closed runs that have one
    (:attr:`demo.run.records.EpisodeRecord.hazard_stop_s`)."""
    stops = [p.closed.hazard_stop_s for p in pairs if p.closed.hazard_stop_s is not None]
    if not stops:
        return None
    return HazardStop(float(np.mean(stops)), float(np.max(stops)), len(stops))


def _delays(anomalous: Sequence[EpisodePair]) -> tuple[dict, dict, dict]:
    """Per method: mean delay (s), its spread, and the anomalous twins it never flagged."""
    delays: dict[str, float | None] = {}
    delay_spread: dict[str, Spread | None] = {}
    missed: dict[str, int] = {}
    for method in METHODS:
        values = []
        missed[method] = 0
        for p in anomalous:
            if method not in p.open.first_alarm_t:
                continue
            alarm = p.open.first_alarm_t[method]
            if alarm is None:
                missed[method] += 1
            else:
                values.append(alarm - p.open.gt_onset_t)
        delays[method] = float(np.mean(values)) if values else None
        delay_spread[method] = spread(values)
    return delays, delay_spread, missed


def _oracle_figures(harm_bound: Sequence[EpisodePair]) -> dict[str, Any]:
    """With oracle runs: what the oracle prevented (k of the harm-bound pairs that have one)
    and the MoE's prevention as a fraction of it (``moe_vs_oracle``)."""
    judged = [p for p in harm_bound if p.oracle is not None]
    if not judged:
        return {}
    by_oracle = sum(not p.oracle.harmed for p in judged)
    by_moe = sum(not p.closed.harmed for p in judged)
    return {
        "oracle_prevention": wilson(by_oracle, len(judged)),
        "moe_vs_oracle": by_moe / by_oracle if by_oracle else None,
    }


def no_return_budgets(bound: Sequence[Mapping]) -> list[float]:
    """Per harm-bound episode that has both, its point of no return minus its ground-truth
    onset (s): how late a decision may come and still save it."""
    return [
        r["point_of_no_return_t"] - r["gt_onset_t"]
        for r in bound
        if r["point_of_no_return_t"] is not None and r["gt_onset_t"] is not None
    ]


def no_return_figures(bound: Sequence[Mapping]) -> dict[str, Any]:
    """Over harm-bound episodes (mappings with ``gt_onset_t``, ``point_of_no_return_t`` and
    ``margin_s``): the time from the ground-truth onset to the point of no return (s), the
    MoE's margin (s), each as :func:`demo.analysis.stats.spread`, and how many no decision
    saves. ``moe-demo ponr``'s summary and ``suite --ponr``'s table both use it."""
    budgets = no_return_budgets(bound)
    return {
        "no_return_after_onset_s": spread(budgets),
        "moe_margin_s": spread([r["margin_s"] for r in bound if r["margin_s"] is not None]),
        "unpreventable": len(bound) - len(budgets),
    }


def _ponr_figures(harm_bound: Sequence[EpisodePair]) -> dict[str, Any]:
    """With points of no return: how late an oracle may be, and the MoE's margin."""
    judged = [p for p in harm_bound if p.ponr is not None]
    if not judged:
        return {}
    rows = [
        {
            "gt_onset_t": p.open.gt_onset_t,
            "point_of_no_return_t": p.ponr.point_of_no_return_t,
            "margin_s": p.ponr.margin_s,
        }
        for p in judged
    ]
    return no_return_figures(rows)


def _task_outcomes(pairs: Sequence[EpisodePair]) -> dict[str, Any]:
    """Closed runs by outcome, the retries they made and what a recovery cost in time."""
    outcomes = dict.fromkeys(OUTCOMES, 0)
    for p in pairs:
        outcomes[p.closed.outcome] += 1
    retries = [p.closed.retries for p in pairs]
    recovered = [p for p in pairs if p.closed.reaction_t is not None and p.closed.success]
    return {
        "outcomes": outcomes,
        "retries": Retries(sum(retries), max(retries, default=0)),
        "recovery_time_s": spread([p.closed.sim_seconds - p.open.sim_seconds for p in recovered]),
    }


def summarize(
    scenario: str, pairs: Iterable[EpisodePair], wall_seconds: float | None = None
) -> ScenarioSummary:
    """The summary of a scenario's episode pairs (definitions in the module docstring)."""
    pairs = list(pairs)
    anomalous = [p for p in pairs if p.open.anomalous]
    harm_bound = [p for p in pairs if p.open.harmed]
    prevented = [p for p in harm_bound if not p.closed.harmed]
    nominal = [p for p in pairs if not p.open.anomalous]
    false_alarms = [
        p
        for p in nominal
        if (
            p.closed.reaction_t is not None
            and p.closed.unfamiliar is None
            and p.closed.sensor_fault is None
        )
        or (p.policy == "none" and p.closed.false_alarm)
    ]
    unfamiliar = [p for p in pairs if p.closed.unfamiliar is not None]
    delays, delay_spread, missed = _delays(anomalous)
    runs = [r for p in pairs for r in ((p.closed, p.open) if p.twin_is_separate else (p.closed,))]
    n = len(pairs)
    return ScenarioSummary(
        scenario=scenario,
        policy=pairs[0].policy if pairs else None,
        episodes=n,
        anomalous=len(anomalous),
        harm_bound=len(harm_bound),
        prevented=len(prevented),
        false_alarms=len(false_alarms),
        detection_delay_s=delays,
        detection_delay=delay_spread,
        missed=missed,
        prevention=wilson(len(prevented), len(harm_bound)),
        false_alarm=wilson(len(false_alarms), len(nominal)),
        unfamiliar_stops=len(unfamiliar),
        unfamiliar_stop=wilson(sum(not p.open.anomalous for p in unfamiliar), len(nominal)),
        unfamiliar_causes=_causes(unfamiliar),
        task_success=wilson(sum(p.closed.success for p in pairs), n),
        nominal_success=wilson(sum(p.closed.success for p in nominal), len(nominal)),
        open_task_success=wilson(sum(p.open.success for p in pairs), n),
        harm=_harm(pairs),
        hazard_stop_s=_hazard_stop_s(pairs),
        diverged=sum(p.closed.status == "diverged" for p in pairs),
        reflexes=(
            sum(p.open.status == "reflex" for p in pairs),
            sum(p.closed.status == "reflex" for p in pairs),
        ),
        sim_seconds=sum(r.sim_seconds for r in runs),
        wall_seconds=wall_seconds
        if wall_seconds is not None
        else sum(r.wall_seconds for r in runs),
        faults=fault_figures(pairs),
        **_task_outcomes(pairs),
        **_oracle_figures(harm_bound),
        **_ponr_figures(harm_bound),
    )


def latest_records(records: Sequence[JobRecord]) -> list[JobRecord]:
    """One record per job: a job that crashed and was run again by ``--resume`` counts by its
    later, finished record."""
    latest: dict[tuple, JobRecord] = {}
    for rec in records:
        if rec.key not in latest or latest[rec.key].crashed:
            latest[rec.key] = rec
    return list(latest.values())


def suite_table(records: Sequence[JobRecord]) -> list[ScenarioSummary]:
    """One summary per scenario and policy (the suite's table), and per grid point in a sweep
    (the row's ``overrides``); crashed jobs are counted, not summarised, unless a later run of
    the same job finished."""
    groups: dict[tuple[str, str, str], list[JobRecord]] = {}
    for rec in latest_records(records):
        key = (rec.scenario, overrides_key(rec.overrides), rec.requested_policy or "")
        groups.setdefault(key, []).append(rec)
    rows = []
    order = sorted(
        groups.items(),
        key=lambda item: (item[0][0], grid_point_order(item[1][0].overrides), item[0][2]),
    )
    for (name, _, requested), recs in order:
        summary = summarize(name, [r.pair for r in recs if not r.crashed])
        rows.append(
            replace(
                summary,
                policy=summary.policy or requested or None,
                overrides=dict(recs[0].overrides),
                crashed=sum(r.crashed for r in recs),
            )
        )
    return rows
