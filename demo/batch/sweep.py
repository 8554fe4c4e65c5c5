"""``moe-demo sweep SCENARIO... --set KEY=V1,V2 [--set ...]``: a grid over scenario fields.

Each ``--set`` names a field by its dotted path (``monitor.window``, ``rates.monitor_hz``,
``monitor.oracle.latency``, ``supervisor.type``, ``anomaly.force``) and the values to try,
written as in YAML and separated by commas outside brackets (``anomaly.force=[40,60],[60,80]``).
The grid is every combination; each grid point of each scenario is validated by the schema as
a file would be (a bad key or value: exit 2, one line) before anything runs.

A sweep is a suite whose jobs carry their grid point: it runs through the suite's machinery
(worker processes or ``--backend ray``, one JSON line per finished episode with its
``overrides``, ``--resume``), and its table and PNG give per scenario and grid point the
prevention and false-alarm rates with their 95 % intervals.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import yaml

from demo.analysis.report import delay_text, rate_text, table
from demo.analysis.summary import ScenarioSummary
from demo.batch.suite import Job, plan_jobs
from demo.errors import UserError
from demo.run.options import RunOptions
from demo.run.records import grid_point_order


def split_values(text: str) -> list[str]:
    """``"1,2,[3,4]"`` -> ``["1", "2", "[3,4]"]``: commas inside brackets belong to a value."""
    values, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            values.append(text[start:i])
            start = i + 1
    values.append(text[start:])
    return [v.strip() for v in values]


def parse_set(text: str) -> tuple[str, list]:
    """One ``--set KEY=V1,V2,...``: the dotted key and its values, each parsed as YAML.

    Raises:
        UserError: No ``=``, an empty key or value, or a value that is not YAML.
    """
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise UserError(f"--set {text!r}: write KEY=V1,V2,... (e.g. monitor.window=4,8)")
    parsed = []
    for value in split_values(values):
        if not value:
            raise UserError(f"--set {text!r}: an empty value between commas")
        try:
            parsed.append(yaml.safe_load(value))
        except yaml.YAMLError:
            raise UserError(f"--set {key}: {value!r} is not a YAML value") from None
    return key, parsed


def grid(sets: Sequence[str]) -> list[tuple[tuple[str, object], ...]]:
    """Every combination of the ``--set`` values, as override tuples."""
    axes = [parse_set(text) for text in sets]
    keys = [k for k, _ in axes]
    if len(set(keys)) != len(keys):
        raise UserError(f"--set: each key once, got {keys}")
    return [
        tuple(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in axes))
    ]


def plan_sweep(
    paths: Sequence[str],
    points: Sequence[tuple],
    episodes: int | None,
    policy: str | None,
    log_dir: str | None,
    split: str | None = None,
    first_episode: int = 0,
) -> list[Job]:
    """Every (scenario, grid point, episode) job; every grid point is validated first. Each
    grid point logs into its own directory under ``log_dir`` (named after the point).
    Episodes from ``first_episode`` on (:func:`demo.batch.suite.plan_jobs`)."""
    jobs = []
    for path in paths:
        for point in points:
            logs = None if log_dir is None else Path(log_dir) / _slug(point)
            jobs += plan_jobs(
                [path],
                episodes,
                policy,
                RunOptions(log_dir=logs),
                split=split,
                overrides=point,
                first_episode=first_episode,
            )
    return jobs


def _slug(point: Sequence[tuple[str, object]]) -> str:
    """A directory name for a grid point: ``monitor.window=4_rates.monitor_hz=25``."""
    text = "_".join(f"{k}={v}" for k, v in point)
    return "".join(c if c.isalnum() or c in "._=-" else "-" for c in text) or "default"


def point_text(overrides: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in overrides.items()) or "(as in the file)"


def format_sweep(rows: Sequence[ScenarioSummary]) -> str:
    body = [
        [
            r.scenario,
            point_text(r.overrides),
            r.episodes,
            rate_text(r.prevention),
            rate_text(r.false_alarm),
            delay_text(r.detection_delay.get("moe"), quartiles=True),
            r.crashed,
        ]
        for r in rows
    ]
    header = [
        "scenario",
        "grid point",
        "episodes",
        "prevented",
        "false alarms",
        "delay MoE s",
        "crashed",
    ]
    return table(body, header)


def plot_sweep(rows: Sequence[ScenarioSummary], path: Path) -> Path:
    """Prevention (harm-bound scenarios) and false-alarm rates (nominal ones) per grid point,
    with 95 % intervals: one line per scenario."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ordered = sorted((dict(r.overrides) for r in rows), key=grid_point_order)
    points = list(dict.fromkeys(point_text(o) for o in ordered))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    for ax, key, title in (
        (axes[0], "prevention", "prevented (harm-bound episodes)"),
        (axes[1], "false_alarm", "false alarms (nominal episodes)"),
    ):
        for name in sorted({r.scenario for r in rows}):
            xs, ys, lo, hi = [], [], [], []
            for r in rows:
                ci = getattr(r, key)
                if r.scenario != name or ci is None:
                    continue
                xs.append(points.index(point_text(r.overrides)))
                ys.append(100 * ci.value)
                lo.append(100 * (ci.value - ci.low))
                hi.append(100 * (ci.high - ci.value))
            if xs:
                ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=name)
        ax.set_title(title)
        ax.set_ylabel("% of episodes (95 % Wilson interval)")
        ax.set_ylim(-3, 103)
        ax.set_xticks(range(len(points)), points, rotation=20, ha="right")
        if ax.lines:
            ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
