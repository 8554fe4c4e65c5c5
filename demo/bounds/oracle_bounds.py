"""``moe-demo bounds``: how close the monitor's prevention comes to a perfect detector's.

Two results files go in:

* a latency sweep of the oracle alone (``moe-demo sweep ... --set "monitor.experts=[oracle]"
  --set monitor.window=1 --set monitor.oracle.latency=0,0.1,...``): per scenario, what a
  detector that knows the truth prevents when it fires ``latency`` s after the ground-truth
  onset, through the same supervisor (unfiltered, so the latency is the decision's);
* a suite of the same scenarios with the MoE and ``--oracle-latency 0`` (the MoE's pairs and,
  beside each, the zero-latency oracle's run of the same episode).

Out come, per scenario, the oracle's prevention against its latency with the MoE's operating
point on the same axes (its median decision latency over the harm-bound twins, first filtered
alarm minus onset, and its prevention), and the headline ratio: the MoE's prevented count over
the zero-latency oracle's, on the same episodes.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from demo.analysis.report import fmt, rate_text, table
from demo.analysis.stats import rate_json
from demo.analysis.summary import summarize
from demo.run.records import JobRecord

LATENCY_KEY = "monitor.oracle.latency"


def oracle_curves(records: Sequence[JobRecord]) -> dict[str, list[tuple[float, dict]]]:
    """Per scenario, ``[(latency s, prevention_ci)]`` sorted by latency, from a sweep whose
    grid points set ``monitor.oracle.latency`` (other swept keys must be constant)."""
    groups: dict[tuple[str, float], list] = defaultdict(list)
    for rec in records:
        if rec.crashed or LATENCY_KEY not in rec.overrides:
            continue
        groups[(rec.scenario, float(rec.overrides[LATENCY_KEY]))].append(rec.pair)
    curves: dict[str, list[tuple[float, dict]]] = defaultdict(list)
    for (name, latency), pairs in sorted(groups.items()):
        ci = rate_json(summarize(name, pairs).prevention)
        if ci is not None:
            curves[name].append((latency, ci))
    return dict(curves)


def moe_points(records: Sequence[JobRecord]) -> dict[str, dict]:
    """Per scenario of a suite run with ``--oracle-latency 0``: the MoE's median decision
    latency (s, first filtered alarm minus ground-truth onset, over the harm-bound twins the
    MoE flagged), its prevention, the zero-latency oracle's, and their ratio."""
    groups: dict[str, list] = defaultdict(list)
    for rec in records:
        if not rec.crashed:
            groups[rec.scenario].append(rec.pair)
    out = {}
    for name, pairs in sorted(groups.items()):
        summary = summarize(name, pairs)
        delays = [
            p.open.first_alarm_t["moe"] - p.open.gt_onset_t
            for p in pairs
            if p.open.harmed and p.open.first_alarm_t.get("moe") is not None
        ]
        out[name] = {
            "latency_s": float(np.median(delays)) if delays else None,
            "prevention_ci": rate_json(summary.prevention),
            "oracle_prevention_ci": rate_json(summary.oracle_prevention),
            "moe_vs_oracle": summary.moe_vs_oracle,
        }
    return out


def bounds_table(curves: dict, points: dict) -> str:
    """One row per scenario: the oracle's prevention at each swept latency, the MoE's latency,
    prevention, the zero-latency oracle's on the MoE's episodes and their ratio."""
    latencies = sorted({lat for curve in curves.values() for lat, _ in curve})
    rows = []
    for name in sorted(set(curves) | set(points)):
        by_latency = dict(curves.get(name, []))
        moe = points.get(name, {})
        rows.append(
            [
                name,
                *(rate_text(by_latency.get(lat)) for lat in latencies),
                fmt(moe.get("latency_s")),
                rate_text(moe.get("prevention_ci")),
                rate_text(moe.get("oracle_prevention_ci")),
                fmt(moe.get("moe_vs_oracle")),
            ]
        )
    header = [
        "scenario",
        *(f"oracle {lat:g} s" for lat in latencies),
        "MoE latency s",
        "MoE prevented",
        "oracle 0 s, same episodes",
        "MoE / oracle",
    ]
    return table(rows, header)


def _rate_bars(ax, xs: Sequence[float], cis: Sequence[dict], **style) -> None:
    """Rates (%) at ``xs`` with their 95 % Wilson intervals as error bars."""
    ys = [100 * ci["rate"] for ci in cis]
    low = [100 * (ci["rate"] - ci["ci95"][0]) for ci in cis]
    high = [100 * (ci["ci95"][1] - ci["rate"]) for ci in cis]
    ax.errorbar(xs, ys, yerr=[low, high], capsize=3, **style)


def latency_panels(n: int):
    """A figure with one panel per scenario, three to a row: ``(fig, axes)``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(3, n) or 1
    rows = int(np.ceil(n / cols)) or 1
    return plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)


def draw_moe_point(ax, latency: float, ci: dict, left: float, label: str = "MoE") -> None:
    """The MoE's operating point: its decision latency (s) and rate (``ci``, a Wilson
    interval as JSON); a latency left of ``left`` (an alarm long before the onset) is drawn at
    ``left`` with an arrow and its value."""
    x = max(latency, left)
    _rate_bars(ax, [x], [ci], marker="<" if latency < left else "s", color="tab:red",
               ls="none", label=label)  # fmt: skip
    if latency < left:
        ax.annotate(f"{latency:.2f} s", (x, 100 * ci["rate"]), textcoords="offset points",
                    xytext=(8, -12), fontsize=7, color="tab:red")  # fmt: skip


def save_panels(fig, axes, n: int, path: Path) -> Path:
    """Hide the panels past the ``n`` used, lay out and write the figure to ``path``."""
    import matplotlib.pyplot as plt

    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_bounds(curves: dict, points: dict, path: Path, left: float = -0.3) -> Path:
    """One panel per scenario: the oracle's prevention (95 % intervals) against its latency
    (the sweep; and at 0 s on the MoE's own episodes, the suite's oracle runs), and the MoE's
    operating point (:func:`draw_moe_point`)."""
    names = sorted(set(curves) | set(points))
    fig, axes = latency_panels(len(names))
    for ax, name in zip(axes.flat, names, strict=False):
        curve = curves.get(name, [])
        if curve:
            _rate_bars(ax, [lat for lat, _ in curve], [ci for _, ci in curve], marker="o",
                       color="tab:blue", label="oracle (sweep)")  # fmt: skip
        moe = points.get(name, {})
        zero = moe.get("oracle_prevention_ci")
        if zero is not None:
            _rate_bars(ax, [0.0], [zero], marker="D", mfc="none", color="tab:blue", ls="none",
                       label="oracle 0 s, the MoE's episodes")  # fmt: skip
        ci, latency = moe.get("prevention_ci"), moe.get("latency_s")
        if ci is not None and latency is not None:
            draw_moe_point(ax, latency, ci, left)
        ax.set_title(name, fontsize=9)
        ax.set_xlim(left - 0.08, 1.05)
        ax.set_ylim(-3, 103)
        ax.set_xlabel("decision latency after the onset (s)")
        ax.set_ylabel("prevented (%)")
        ax.legend(fontsize=7, loc="center right")
    return save_panels(fig, axes, len(names), path)
