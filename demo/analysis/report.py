"""Plain-text tables for the terminal."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from demo.analysis.stats import Rate, Spread
from demo.analysis.summary import ScenarioSummary
from demo.run.records import OUTCOMES


def fmt(value: object, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def table(rows: Sequence[Sequence[object]], header: Sequence[str]) -> str:
    """A left-aligned text table with a rule under the header."""
    cells = [[str(h) for h in header]] + [[fmt(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _harm_cell(summary: ScenarioSummary) -> str:
    """Every harm figure of a summary that is not zero both ways, open / closed, or ``-``."""
    figures = summary.harm.values()
    return "; ".join(h.text() for h in figures if h.open or h.closed) or "-"


def rate_text(rate: Rate | Mapping | None) -> str:
    """``"12/13 92% [67-99]"`` from a rate (or its JSON form); ``-`` when nothing was counted."""
    if rate is None:
        return "-"
    return (rate if isinstance(rate, Rate) else Rate.from_json(rate)).text()


def delay_text(spread: Spread | None, quartiles: bool = False) -> str:
    """A delay's median (s), with its quartiles if asked: ``-0.28 [-0.35, 0.10]``."""
    if spread is None:
        return "-"
    text = f"{spread['median']:.2f}"
    return text + f" [{spread['q25']:.2f}, {spread['q75']:.2f}]" if quartiles else text


def prevention_table(summaries: Sequence[ScenarioSummary]) -> str:
    """The suite's table: one row per scenario.

    ``prevention`` is prevented of harm-bound pairs, ``false alarms`` stopped on an anomaly of
    nominal pairs, each with its 95 % Wilson interval in brackets; where a run stopped on an
    unfamiliar setup, a last column counts those stops and their causes. Delays are medians
    over the anomalous twins (s, negative: before the ground-truth onset), the MoE's with its
    quartiles.
    ``harm open / closed`` shows each harm figure its world declares (summed amounts, or
    peaks), ``stop s`` the longest time from a decision to the hazard's end (pouring: the
    last outflow)."""
    several = len({s.policy for s in summaries}) > 1  # e.g. suite --policy retreat,recover
    rows = []
    for s in summaries:
        spreads = s.detection_delay
        stop = s.hazard_stop_s
        rows.append(
            [
                s.scenario,
                *([s.policy] if several else []),
                s.episodes,
                s.anomalous,
                s.harm_bound,
                rate_text(s.prevention),
                rate_text(s.false_alarm),
                delay_text(spreads.get("moe"), quartiles=True),
                delay_text(spreads.get("gmr")),
                delay_text(spreads.get("vlm")),
                f"{s.missed.get('moe', 0)}",
                _harm_cell(s),
                "-" if not stop else f"{stop.max:.2f}",
                (s.crashed or 0) + s.diverged,
            ]
        )
    if any(s.has_oracle for s in summaries):  # suite --oracle-latency
        for row, s in zip(rows, summaries, strict=True):
            row += [rate_text(s.oracle_prevention), fmt(s.moe_vs_oracle)]
        extra_header = ["oracle prevented", "MoE / oracle"]
    else:
        extra_header = []
    if any(s.unfamiliar_stops for s in summaries):  # stops on what the monitor never saw
        for row, s in zip(rows, summaries, strict=True):
            causes = ", ".join(f"{k} {v}" for k, v in s.unfamiliar_causes.items())
            row.append(f"{s.unfamiliar_stops}" + (f" ({causes})" if causes else ""))
        extra_header.append("unfamiliar stops (cause)")
    if any(any(s.reflexes) for s in summaries):  # a joint past its limits stopped the arm
        for row, s in zip(rows, summaries, strict=True):
            row.append(f"{s.reflexes[0]} / {s.reflexes[1]}")
        extra_header.append("reflexes open / closed")
    if any(s.has_ponr for s in summaries):  # suite --ponr
        for row, s in zip(rows, summaries, strict=True):
            row += [
                delay_text(s.no_return_after_onset_s, quartiles=True),
                delay_text(s.moe_margin_s, quartiles=True),
            ]
        extra_header += ["no return after onset s [IQR]", "MoE margin s [IQR]"]
    return table(
        rows,
        [
            "scenario",
            *(["policy"] if several else []),
            "episodes",
            "anomalous",
            "harm-bound",
            "prevented [95% CI]",
            "false alarms [95% CI]",
            "delay MoE s [IQR]",
            "delay GMR s",
            "delay VLM s",
            "missed MoE",
            "harm open / closed",
            "stop s",
            "crashed",
            *extra_header,
        ],
    )


def outcome_table(summaries: Sequence[ScenarioSummary]) -> str:
    """Task outcomes, one row per scenario and policy: task success closed loop and of the
    open-loop twins (k/n, 95 % Wilson interval), the closed runs' outcomes (success / aborted
    after retries / failed), the recover policy's retries (total, most in one run) and what a
    recovery cost in time (s more than the twin: median [max], over the runs that reacted and
    still succeeded)."""
    rows = []
    for s in summaries:
        outcomes = s.outcomes
        cost = s.recovery_time_s
        rows.append(
            [
                s.scenario,
                s.policy or "-",
                s.episodes,
                rate_text(s.task_success),
                rate_text(s.open_task_success),
                " / ".join(str(outcomes.get(k, 0)) for k in OUTCOMES),
                f"{s.retries.total} ({s.retries.max})",
                "-" if cost is None else f"{cost['median']:.1f} [{cost['max']:.1f}]",
                _harm_cell(s),
            ]
        )
    return table(
        rows,
        [
            "scenario",
            "policy",
            "episodes",
            "task success [95% CI]",
            "open loop [95% CI]",
            "success / aborted / failed",
            "retries (max)",
            "recovery s [max]",
            "harm open / closed",
        ],
    )


def fault_table(summaries: Sequence[ScenarioSummary]) -> str | None:
    """How the monitor met the sensor faults, one row per scenario and policy with faults
    drawn or a sensor named failing (:mod:`demo.analysis.fault_figures`); None without any."""
    rows = []
    for s in summaries:
        f = s.faults
        if f is None:
            continue
        rows.append(
            [
                s.scenario,
                s.policy or "-",
                f.faults,
                rate_text(f.reported),
                delay_text(f.report_delay, quartiles=True),
                rate_text(f.false_reports),
                rate_text(s.false_alarm),
                f.sensor_fault_stops,
                rate_text(s.prevention),
            ]
        )
    if not rows:
        return None
    return table(
        rows,
        [
            "scenario",
            "policy",
            "faults",
            "reported [95% CI]",
            "report delay s [IQR]",
            "runs with a false report",
            "false alarms [95% CI]",
            "sensor-fault stops",
            "prevented [95% CI]",
        ],
    )
