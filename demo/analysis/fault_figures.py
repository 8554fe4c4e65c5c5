"""How the monitor met a scenario's sensor faults (``faults:``, :mod:`robots.faults`).

Over the closed-loop runs of a scenario's pairs, each drawn fault that began before its run
ended is one *fault*:

* ``reported``: the monitor named the fault's sensor (:mod:`detectors.sensor_health`) at a
  tick from the fault's start to :data:`REPORT_SLACK_S` after its end; ``report_delay`` the
  spread of (first such report - fault start), s;
* ``false_reports``: runs in which the monitor named a sensor at a tick outside every window
  of a fault on it, or of a late tick (with the same slack): a sound sensor called failing;
* ``sensor_fault_stops``: runs the supervisor halted on failing sensors
  (``on_sensor_fault: halt``, or no expert left that can judge), apart from false alarms.

A false alarm in a faulted nominal run is one the fault caused or let through: the rates beside
those of the scenario without the fault (docs/faults.md) say which.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from demo.analysis.stats import Rate, Spread, rate_json, spread, wilson
from demo.run.records import EpisodePair, EpisodeRecord

# s after a fault's end that its report may still begin: a late frame arrives after the delay
# ends, and a camera's age limit (3 periods, 0.24-0.3 s) runs past the last dropped frame.
REPORT_SLACK_S = 0.5


@dataclass(frozen=True)
class FaultFigures:
    """A scenario's sensor-fault figures (definitions in the module docstring)."""

    faults: int
    reported: Rate | None
    report_delay: Spread | None
    false_reports: Rate | None
    sensor_fault_stops: int

    def to_json(self) -> dict:
        return {
            "faults": self.faults,
            "reported_ci": rate_json(self.reported),
            "report_delay_s": self.report_delay,
            "false_reports_ci": rate_json(self.false_reports),
            "sensor_fault_stops": self.sensor_fault_stops,
        }


def fault_figures(pairs: Sequence[EpisodePair]) -> FaultFigures | None:
    """The figures over ``pairs``' closed runs; None when no run had a fault drawn and the
    monitor named no sensor failing."""
    runs = [p.closed for p in pairs]
    if not any(r.faults or r.fault_reports for r in runs):
        return None
    began = [(r, f) for r in runs for f in r.faults if f["start"] < r.sim_seconds]
    delays = [_report_delay(r, f) for r, f in began]
    found = [d for d in delays if d is not None]
    false = sum(_falsely_reported(r) for r in runs)
    return FaultFigures(
        faults=len(began),
        reported=wilson(len(found), len(began)),
        report_delay=spread(found),
        false_reports=wilson(false, len(runs)),
        sensor_fault_stops=sum(r.sensor_fault is not None for r in runs),
    )


def _report_delay(run: EpisodeRecord, fault: dict) -> float | None:
    """s from the fault's start to the first report of its sensor in its window, or None."""
    for t in run.fault_reports.get(fault["sensor"], []):
        if fault["start"] <= t <= fault["end"] + REPORT_SLACK_S:
            return t - fault["start"]
    # A report that began before the fault and still stands counts only from the start: the
    # rising edges say when reports began, so one running into the window is not seen here.
    return None


def _falsely_reported(run: EpisodeRecord) -> bool:
    """Whether some report began outside every window of a fault on its sensor (a late tick
    counts for every sensor: the monitor saw none of them meanwhile, its camera's frames
    included)."""
    for sensor, times in run.fault_reports.items():
        windows = [
            (f["start"], f["end"] + REPORT_SLACK_S)
            for f in run.faults
            if f["sensor"] in (sensor, "clock")
        ]
        if any(not any(lo <= t <= hi for lo, hi in windows) for t in times):
            return True
    return False
