"""A scenario's goals (its ``expect:`` section) against a summary's rates and their intervals.

Each goal is judged by the rate's 95 % Wilson interval, not by its point estimate alone:

* ``met``: the whole interval clears the goal (a minimum: the lower bound reaches it; a
  maximum: the upper bound stays at or under it);
* ``missed``: the whole interval lies on the wrong side (the episodes show the goal is not met);
* ``not shown``: the interval straddles the goal (more episodes would decide).

``moe-demo suite`` and ``moe-demo run`` print every goal that is not met, so a user sees at
once what a change broke (or what the episode count cannot yet show).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from demo.analysis.stats import Rate
from demo.analysis.summary import ScenarioSummary
from demo.config.scenario import Expectations

# goal field -> (summary field of its Rate, what it counts, is the goal a minimum)
GOALS = {
    "prevention_rate": ("prevention", "prevention", True),
    "false_alarm_rate": ("false_alarm", "false alarms", False),
    "task_success_rate": ("nominal_success", "nominal task success", True),
}


@dataclass(frozen=True)
class Verdict:
    scenario: str
    goal: str
    target: float
    rate: Rate
    status: str  # met, missed, not shown

    def text(self) -> str:
        bound = "at least" if GOALS[self.goal][2] else "at most"
        return (
            f"{self.scenario}: {GOALS[self.goal][1]} {self.rate.text()} against {bound} "
            f"{100 * self.target:g}%: {self.status}"
        )

    def to_json(self) -> dict:
        return {"goal": self.goal, "target": self.target, "status": self.status}


def _status(rate: Rate, target: float, minimum: bool) -> str:
    if minimum:
        return "met" if rate.low >= target else "missed" if rate.high < target else "not shown"
    return "met" if rate.high <= target else "missed" if rate.low > target else "not shown"


def judge(expect: Expectations, summary: ScenarioSummary) -> list[Verdict]:
    """One verdict per stated goal whose rate the summary has (a scenario without nominal
    episodes has no false-alarm rate, so an inherited false-alarm goal does not apply)."""
    verdicts = []
    for goal, (key, _, minimum) in GOALS.items():
        target, rate = getattr(expect, goal), getattr(summary, key)
        if target is None or rate is None:
            continue
        verdicts.append(
            Verdict(summary.scenario, goal, target, rate, _status(rate, target, minimum))
        )
    return verdicts


def unmet_text(verdicts: Iterable[Verdict]) -> str:
    """The lines a suite prints at its end: every goal not met, or that all were."""
    verdicts = list(verdicts)
    unmet = [v for v in verdicts if v.status != "met"]
    if not verdicts:
        return ""
    if not unmet:
        return f"all {len(verdicts)} goals of the scenario files met (95 % intervals)"
    lines = [f"{len(unmet)} of {len(verdicts)} goals not cleared by their 95 % Wilson interval:"]
    return "\n".join(lines + [f"  {v.text()}" for v in unmet])
