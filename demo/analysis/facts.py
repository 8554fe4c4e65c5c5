"""``moe-demo facts RESULTS``: the per-episode details behind a suite's table, per scenario.

The suite's table gives rates and sums; reading a result also needs the spreads and the
exceptions: how long after the ground-truth onset the supervisor reacted (negative: before),
how long the hazard took to end after the decision, which episodes were missed or stopped by
a false alarm, which expert decided, which stopped on a setup new to the models and why. All
from the results file's records (DESIGN.md's definitions: an open-loop twin per closed run).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence

from demo.run.records import EpisodePair


def _span(values: Sequence[float], digits: int = 2) -> str:
    if not values:
        return "-"
    lo, hi = min(values), max(values)
    return f"{lo:.{digits}f}" if lo == hi else f"{lo:.{digits}f} to {hi:.{digits}f}"


def _expert(reason: str) -> str:
    """The expert named in a reaction's reason (``retreat on an anomaly flagged by gmr``)."""
    return reason.rsplit(" by ", 1)[-1] if " by " in reason else "-"


def _reaction_expert(pair: EpisodePair) -> str:
    """The expert the closed run's first reaction followed (older records: from its reason)."""
    return pair.closed.reaction_expert or _expert(pair.closed.reason)


def scenario_facts(pairs: Sequence[EpisodePair]) -> dict[str, str]:
    """Named one-line facts of one scenario's pairs (for :func:`format_facts`)."""
    reacted = [p for p in pairs if p.closed.reaction_t is not None]
    # s from the twin's ground-truth onset to the closed run's reaction (negative: before)
    delays = {
        p.open.episode: p.closed.reaction_t - p.open.gt_onset_t
        for p in reacted
        if p.open.gt_onset_t is not None
    }
    early = [episode for episode, delay in delays.items() if delay < 0.0]
    stops = [p.closed.hazard_stop_s for p in reacted if p.closed.hazard_stop_s is not None]
    bound = [p for p in pairs if p.open.harmed]
    missed = [p.open.episode for p in bound if p.closed.harmed]
    facts = {
        "episodes": str(len(pairs)),
        "success open / closed": (
            f"{sum(p.open.success for p in pairs)} / {sum(p.closed.success for p in pairs)}"
        ),
        "reacted": f"{len(reacted)} ({dict(Counter(_reaction_expert(p) for p in reacted))})",
        "reaction - onset s": _span(list(delays.values())),
        "reacted before the onset (episodes)": ", ".join(map(str, early)) or "-",
        "decision to hazard end s": f"{_span(stops)} over {len(stops)} runs",
        "harm-bound not prevented (episodes)": ", ".join(map(str, missed)) or "-",
    }
    unfamiliar = [p.closed for p in reacted if p.closed.unfamiliar is not None]
    if unfamiliar:  # stops on a setup new to the models, not on an anomaly
        facts["stopped as unfamiliar (episode: what was new)"] = "; ".join(
            f"{r.episode}: {r.unfamiliar}" for r in unfamiliar
        )
    if any(p.closed.retries for p in pairs):  # the recover policy
        outcomes = Counter(p.closed.outcome for p in pairs)
        facts["outcomes (closed)"] = ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()))
        aborted = [p.closed for p in pairs if p.closed.outcome == "aborted_after_retries"]
        facts["aborted (episode: reason)"] = (
            "; ".join(f"{r.episode}: {r.reason}" for r in aborted) or "-"
        )
    for figure in pairs[0].open.harm_figures if pairs else ():
        name = figure.name
        opened = [p.open.harm.get(name, 0.0) for p in bound]
        closed = [p.closed.harm.get(name, 0.0) for p in bound]
        facts[f"{name} per harm-bound episode, open / closed"] = (
            f"{_span(opened, 1)} / {_span(closed, 1)} {figure.unit}"
        )
    return facts


def format_facts(by_scenario: dict[str, Iterable[EpisodePair]]) -> str:
    lines = []
    for scenario, pairs in sorted(by_scenario.items()):
        lines.append(scenario)
        for name, value in scenario_facts(list(pairs)).items():
            lines.append(f"  {name}: {value}")
    return "\n".join(lines)
