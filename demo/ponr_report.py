"""``moe-demo ponr``'s results file and tables: per episode, and one row per scenario.

The results file (``ponr --results FILE``) holds one JSON object per finished episode
(:class:`demo.ponr.EpisodePonr` with its scenario's name and split), appended as each
finishes, so an interrupted run keeps them and a rerun skips them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from demo.errors import UserError
from demo.ponr import READ_OFF
from demo.report import delay_text, fmt, table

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
    """One row per (scenario, :func:`demo.ponr.ponr_summary`): over the harm-bound episodes,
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
