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


def prevention_table(summaries: Sequence[dict]) -> str:
    """The suite's table: one row per scenario."""
    rows = []
    for s in summaries:
        d = s["detection_delay_s"]
        rate = s["prevention_rate"]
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
                "-"
                if not (s["spilled_open"] or s["spilled_closed"])
                else f"{s['spilled_open']:.0f} / {s['spilled_closed']:.0f}",
                "-" if not s.get("flow_stop_s") else f"{s['flow_stop_s']['max']:.2f}",
                s.get("crashed", 0),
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
            "spill ml open / closed",
            "flow stop s",
            "crashed",
        ],
    )
