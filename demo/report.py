"""Plain-text tables for the terminal."""

from __future__ import annotations

from collections.abc import Sequence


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


def harm_text(harm: dict) -> str:
    """``"5737 / 0 ml"``: a harm figure's open-loop and closed-loop aggregate with its unit."""
    return f"{harm['open']:.0f} / {harm['closed']:.0f} {harm['unit']}"


def prevention_table(summaries: Sequence[dict]) -> str:
    """The suite's table: one row per scenario. ``harm open / closed`` shows each harm figure
    its world declares (summed amounts, or peaks), ``stop s`` the longest time from a decision
    to the hazard's end (pouring: the last outflow)."""
    rows = []
    for s in summaries:
        d = s["detection_delay_s"]
        rate = s["prevention_rate"]
        harm = [harm_text(h) for h in s["harm"].values() if h["open"] or h["closed"]]
        stop = s.get("hazard_stop_s")
        rows.append(
            [
                s["scenario"],
                s["episodes"],
                s["anomalous"],
                s["harm_bound"],
                s["prevented"],
                "-" if rate is None else f"{100 * rate:.0f}%",
                s["false_alarms"],
                fmt(d.get("moe")),
                fmt(d.get("gmr")),
                fmt(d.get("vlm")),
                f"{s['missed'].get('moe', 0)}",
                "; ".join(harm) or "-",
                "-" if not stop else f"{stop['max']:.2f}",
                s.get("crashed", 0) + s.get("diverged", 0),
            ]
        )
    return table(
        rows,
        [
            "scenario",
            "episodes",
            "anomalous",
            "harm-bound",
            "prevented",
            "prevention",
            "false alarms",
            "delay MoE s",
            "delay GMR s",
            "delay VLM s",
            "missed MoE",
            "harm open / closed",
            "stop s",
            "crashed",
        ],
    )
