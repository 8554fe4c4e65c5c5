"""``moe-demo calibration TASK``: the experts' reliability diagrams and ECEs, before and after.

``moe-demo train`` calibrates both experts on the VLM's validation episodes (training stream,
never an evaluation set) and writes what it measured to ``models/TASK/calibration.json``:

* ``vlm``: the classifier's top-label probability against its accuracy on held-out frames,
  before and after temperature scaling;
* ``vlm_expert``: the VLM expert's confidence (eqs. 6-7 on g(s)) against whether its anomaly
  verdict was right, with the temperature, and with the temperature and the OOD weight; and
  the verdict's probability (eq. 6 without its ``1/|g|``, which halves a sure verdict in a
  two-state interval on purpose, so that the other expert decides there);
* ``gmr``: the GMR expert's confidence (eq. 5) against whether its verdict was right, at the
  uncalibrated alpha and at the chosen one.

This module reads that file: a table of the ECEs and a PNG of the reliability diagrams.
"""

from __future__ import annotations

import json
from pathlib import Path

CALIBRATION_FILE = "calibration.json"

# (section, key of the "before" bins, key of the "after" bins, what the panel shows)
PANELS = (
    ("vlm", "reliability_before", "reliability_after", "VLM classifier (top label)"),
    ("vlm_expert", None, "reliability", "VLM expert (eqs. 6-7), calibrated"),
    ("gmr", "reliability_before", "reliability_after", "GMR expert (eq. 5)"),
)


def load_calibration(directory: Path) -> dict:
    """``directory/calibration.json``; FileNotFoundError names the command that writes it."""
    path = Path(directory) / CALIBRATION_FILE
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: no calibration record; `moe-demo train TASK` writes it with the models"
        )
    return json.loads(path.read_text())


def calibration_rows(data: dict) -> list[tuple[str, str, float | None, float | None, str]]:
    """``(expert, what, ECE before, ECE after, setting)`` per calibrated quantity."""
    rows = []
    vlm = data.get("vlm") or {}
    if vlm:
        rows.append(
            (
                "vlm",
                "class probability",
                vlm["ece_before"],
                vlm["ece_after"],
                f"T = {vlm['temperature']:.2f} on {vlm['n_val_frames']} frames",
            )
        )
    expert = data.get("vlm_expert") or {}
    if expert:
        rows.append(
            (
                "vlm",
                "expert confidence (with the OOD weight)",
                expert["ece"],
                expert["ece_with_ood"],
                f"{expert['frames']} frames",
            )
        )
        if "ece_verdict_probability" in expert:  # in files whose training measured it
            rows.append(
                (
                    "vlm",
                    "verdict probability (eq. 6, no 1/|g|)",
                    expert["ece"],
                    expert["ece_verdict_probability"],
                    f"{expert['transition_frames']} of the frames in a two-state interval",
                )
            )
    gmr = data.get("gmr") or {}
    if gmr:
        rows.append(
            (
                "gmr",
                "expert confidence",
                gmr["ece_before"],
                gmr["ece_after"],
                _gmr_setting(gmr),
            )
        )
    return rows


def _gmr_setting(gmr: dict) -> str:
    """What the GMR's alpha became: the fitted one, or the prior kept because the fitted one
    raised the held-out ECE (calibration files from before the guard applied it always)."""
    where = f"on {gmr['ticks']} ticks"
    fitted = gmr.get("alpha_fitted", gmr["alpha"])
    if gmr.get("applied", True):
        text = f"alpha {gmr['alpha_before']:g} -> {fitted:.2f}"
    else:
        ece = gmr.get("ece_fitted")
        text = f"alpha {gmr['alpha_before']:g} kept (fitted {fitted:.2f} not applied" + (
            f": ECE {ece:.3f})" if ece is not None else ")"
        )
    if gmr.get("alpha_normal_applied"):
        text += f", the normal side's {gmr['alpha_normal']:.2f}"
    return f"{text} {where}"


def calibration_table(data: dict) -> str:
    lines = [
        f"{'expert':<6}  {'what':<40}  {'ECE before':>10}  {'ECE after':>9}  setting",
        f"{'-' * 6}  {'-' * 40}  {'-' * 10}  {'-' * 9}  {'-' * 7}",
    ]
    for expert, what, before, after, setting in calibration_rows(data):
        lines.append(f"{expert:<6}  {what:<40}  {before:>10.3f}  {after:>9.3f}  {setting}")
    return "\n".join(lines)


def plot_calibration(data: dict, out: Path, title: str = "") -> Path:
    """Reliability diagrams (accuracy against mean confidence per bin; the diagonal is a
    calibrated expert), one panel per expert, before and after."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [p for p in PANELS if data.get(p[0])]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.2), squeeze=False)
    for ax, (section, before_key, after_key, label) in zip(axes[0], panels, strict=True):
        sec = data[section]
        ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--")
        series = [("before", before_key, "tab:red"), ("after", after_key, "tab:blue")]
        if section == "vlm_expert":
            series = [
                ("temperature", "reliability", "tab:red"),
                ("temperature + OOD", "reliability_with_ood", "tab:blue"),
                ("verdict probability (no 1/|g|)", "reliability_verdict_probability", "tab:green"),
            ]
        elif not sec.get("applied", True):  # a fitted setting the guard refused
            series = [
                ("kept", before_key, "tab:red"),
                ("fitted, not applied", after_key, "tab:blue"),
            ]
        if section == "gmr" and sec.get("alpha_normal_applied"):
            series.append(("with the normal side's alpha", "reliability_alpha_normal", "tab:green"))
        for name, key, colour in series:
            if key is None or key not in sec:
                continue
            rel = sec[key]
            pts = [
                (c, a, n)
                for c, a, n in zip(rel["confidence"], rel["accuracy"], rel["count"], strict=True)
                if n
            ]
            if not pts:
                continue
            c, a, n = zip(*pts, strict=True)
            total = max(sum(n), 1)
            ax.plot(c, a, "-o", color=colour, label=f"{name}: ECE {rel['ece']:.3f}")
            ax.scatter(c, a, s=[400 * k / total + 4 for k in n], color=colour, alpha=0.3)
        ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="confidence", ylabel="share right", title=label)
        ax.legend(loc="upper left", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
