"""``moe-demo ponr``'s results file and tables: per episode, and one row per scenario.

The results file (``ponr --results FILE``) holds one JSON object per finished episode
(:class:`demo.bounds.ponr.EpisodePonr` with its scenario's name and split), appended as each
finishes, so an interrupted run keeps them and a rerun skips them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from demo.analysis.report import delay_text, fmt, table
from demo.analysis.stats import wilson
from demo.analysis.summary import no_return_budgets
from demo.bounds.oracle_bounds import draw_moe_point, latency_panels, save_panels
from demo.bounds.ponr import READ_OFF
from demo.errors import UserError

EPISODE_KEYS = ("gt_onset_t", "harm_onset_t", "point_of_no_return_t", "moe_decision_t", "margin_s")


def read_rows(path: str | Path) -> list[dict]:
    """Every finished episode in a ``ponr --results`` file ([] if there is none yet)."""
    path = Path(path)
    if not path.exists():
        return []
    rows = []
    with path.open() as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                raise UserError(
                    f"{path}: line {n} is not JSON (a cut-off write? delete that line)"
                ) from None
    return rows


def episode_table(rows: Sequence[dict]) -> str:
    """One line per episode: onset, harm, point of no return, the MoE's decision and margin."""
    return table(
        [[r["episode"], *(fmt(r[k]) for k in EPISODE_KEYS), r["moe_prevented"]] for r in rows],
        ["episode", "onset", "harm", "no return", "MoE decision", "margin", "prevented"],
    )


def summary_table(summaries: Sequence[tuple[str, dict]]) -> str:
    """One row per (scenario, :func:`demo.bounds.ponr.ponr_summary`): over the harm-bound episodes,
    how long after the onset a decision may come (median [quartiles]), how many no decision
    saves, what a zero-latency oracle prevents and one late by each of :data:`READ_OFF` (every
    decision up to onset + latency prevents: read off the points of no return, a lower bound
    where prevention is not monotone), the latency that still prevents half, and the MoE's
    margin and prevention."""
    rows = []
    for name, s in summaries:
        n0 = s["oracle_0s_prevented"][1]
        moe = s["moe_prevented"]
        rows.append(
            [
                name,
                s["episodes"],
                s["harm_bound"],
                s["unpreventable"],
                delay_text(s["no_return_after_onset_s"], quartiles=True),
                " / ".join(str(k) for k in s["oracle_prevented_by_latency"].values()) + f" of {n0}",
                fmt(s["latency_to_prevent_half_s"]),
                delay_text(s["moe_margin_s"], quartiles=True),
                "-" if moe is None else f"{moe['k']}/{moe['n']}",
            ]
        )
    return table(
        rows,
        [
            "scenario",
            "episodes",
            "harm-bound",
            "no decision saves",
            "no return after onset s [IQR]",
            "oracle " + " / ".join(f"{x:g}" for x in READ_OFF) + " s",
            "latency for half s",
            "MoE margin s [IQR]",
            "MoE prevented",
        ],
    )


def plot_ponr(
    results: Sequence[tuple[str, Sequence[dict]]], path: Path, left: float = -0.5
) -> Path:
    """One panel per scenario: the share of harm-bound episodes that every decision up to
    ``onset + latency`` saves, against the latency (-0.5 to 1 s; read off the points of no
    return, a step per episode), and the MoE's operating point (its median decision latency
    after the onset, its prevention with the 95 % Wilson interval;
    :func:`demo.bounds.oracle_bounds.draw_moe_point`)."""
    fig, axes = latency_panels(len(results))
    latencies = np.linspace(left, 1.0, 301)
    for ax, (name, rows) in zip(axes.flat, results, strict=False):
        bound = [r for r in rows if r["harm_onset_t"] is not None]
        budgets = no_return_budgets(bound)
        if bound:
            share = [100 * sum(b >= lat - 1e-9 for b in budgets) / len(bound) for lat in latencies]
            ax.plot(latencies, share, color="tab:blue", drawstyle="steps-post",
                    label=f"every decision up to onset + x saves (n={len(bound)})")  # fmt: skip
        decided = [r for r in bound if r["moe_decision_t"] is not None]
        rate = wilson(sum(bool(r["moe_prevented"]) for r in bound), len(bound))
        if decided and rate is not None:
            latency = float(np.median([r["moe_decision_t"] - r["gt_onset_t"] for r in decided]))
            draw_moe_point(ax, latency, rate.to_json(), left, label="MoE (median latency)")
        ax.axvline(0.0, color="0.8", lw=0.8, zorder=0)
        ax.set_title(name, fontsize=9)
        ax.set_xlim(left - 0.05, 1.02)
        ax.set_ylim(-3, 103)
        ax.set_xlabel("decision latency after the ground-truth onset (s)")
        ax.set_ylabel("harm-bound episodes saved (%)")
        ax.legend(fontsize=7, loc="lower left")
    return save_panels(fig, axes, len(results), path)
