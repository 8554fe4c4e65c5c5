"""The paper's Table I as text: frame-wise and segmental scores of each method beside the
paper's, and per anomaly type (the result of :func:`demo.batch.evaluation.evaluate`)."""

from __future__ import annotations

from demo.analysis.report import fmt, table

# Fusion rules recomputed from the logged expert outputs, by row name (detectors.fusion).
ALTERNATIVE_RULES = {
    "eq8": "winner_takes_all",
    "weighted": "weighted",
    "gmr_first": "gmr_alarm_first",
}
METHODS = ("moe", "gmr", "vlm", *ALTERNATIVE_RULES)
# Column heads of the per-anomaly table, one per method.
SHORT_NAMES = {
    "moe": "MoE",
    "gmr": "GMR",
    "vlm": "VLM",
    "eq8": "eq. 8",
    "weighted": "weighted",
    "gmr_first": "GMR first",
}


def format_table(result: dict) -> str:
    paper = result.get("paper", {})
    rows = []
    names = {
        "moe": f"MoE ({result.get('fusion', 'as logged')})",
        "gmr": "GMR",
        "vlm": "VLM (CondNET)",
        "eq8": "  eq. 8 (recomputed)",
        "weighted": "  weighted vote",
        "gmr_first": "  GMR alarm first",
    }
    for row in result["rows"]:
        ref = paper.get(row["method"], {})
        # the paper's F1@50 beside the reading it used (IoU per anomaly case)
        paper_f1_50 = f" ({fmt(ref['f1_50'], 1)})" if "f1_50" in ref else ""
        rows.append(
            [names[row["method"]]]
            + [
                f"{fmt(row[k], 1)}" + (f" ({fmt(ref[k], 1)})" if k in ref else "")
                for k in ("acc", "pre", "rec", "f1")
            ]
            + [
                f"{fmt(row['f1_50_iou'], 1)}{paper_f1_50}",
                fmt(row["f1_50"], 1),
                fmt(row["runs"]),
                f"{fmt(row['delay_s'])}" + (f" ({fmt(ref['delay_s'])})" if ref else ""),
                row["missed"],
                fmt(row.get("fp_early"), 0),
                fmt(row.get("f1_early_ok"), 1),
            ]
        )
    header = [
        "method",
        "Acc",
        "Pre",
        "Rec",
        "F1",
        "F1@50 IoU",
        "F1@50 seg",
        "runs",
        "Del s",
        "missed",
        "early FP %",
        "F1 early ok",
    ]
    se = result["skill_executions"]
    lines = [
        f"{result['task']}, {result.get('split', 'dev')} split: {result['episodes']} open-loop "
        "episodes "
        + (f"from episode {result['first_episode']} " if result.get("first_episode") else "")
        + f"({se['successful']} successful, {se['unsuccessful']} unsuccessful skill "
        f"executions)"
        + "".join(f", {k}={v}" for k, v in result.get("overrides", {}).items())
        + "; ours (paper)",
        table(rows, header),
        "",
        "F1@50 IoU: the paper's reading (an anomalous skill execution detected when the IoU of "
        "its anomaly and its alarm exceeds 50 %); F1@50 seg: MS-TCN's segmental F1; runs: "
        "alarm runs per flagged anomalous execution; early FP %: the share of false-positive "
        "ticks that come before their episode's anomaly onset (early warnings); F1 early ok: "
        "frame F1 without counting those",
        "",
        "per anomaly type (F1 / F1@50 IoU / runs / delay s):",
    ]
    per_rows = []
    for anomaly, block in result["per_anomaly"].items():
        by = {r["method"]: r for r in block["rows"]}
        per_rows.append(
            [anomaly, block["episodes"]]
            + [
                f"{fmt(by[m]['f1'], 1)} / {fmt(by[m]['f1_50_iou'], 1)} / {fmt(by[m]['runs'], 1)}"
                f" / {fmt(by[m]['delay_s'])}"
                for m in METHODS
            ]
        )
    lines.append(table(per_rows, ["anomaly", "episodes", *(SHORT_NAMES[m] for m in METHODS)]))
    return "\n".join(lines)
