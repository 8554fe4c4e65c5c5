"""``moe-demo plot EPISODE.npz``: a picture like the paper's Fig. 3.

Rows: for each GMR output modality, the Mahalanobis distance against its threshold; then for
GMR, VLM and the MoE, the confidence and the filtered prediction against the ground truth (the
MoE's row also the confirmed unfamiliar setup, dashed orange, when the log has one). A
dotted line marks each reaction of the supervisor; under ``recover`` a shaded band each wait
and move before a retry, and a dash-dotted line where each retry begins.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo.run.recorder import PHASES


def _modalities(log: dict[str, np.ndarray]) -> list[str]:
    return sorted(
        k[len("gmr/") : -len("/D_M")] for k in log if k.startswith("gmr/") and k.endswith("/D_M")
    )


def plot_episode(path: Path, out: Path | None = None) -> Path:
    """Write the PNG for one episode log; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = dict(np.load(path, allow_pickle=False))
    t = log["t"]
    mods = _modalities(log)
    methods = [m for m in ("gmr", "vlm", "moe") if f"pred/{m}" in log]
    n_rows = len(mods) + len(methods)
    fig, axes = plt.subplots(n_rows, 1, figsize=(8, 1.6 * n_rows + 0.6), sharex=True, squeeze=False)
    axes = axes[:, 0]
    phase = log["phase"]
    reacting = phase == PHASES.index("reaction")
    reactions = t[np.flatnonzero(reacting & (np.diff(phase, prepend=-1) != 0))]  # their starts
    reaction = reactions[0] if len(reactions) else None
    attempt = log.get("attempt", np.zeros_like(t))
    resumed = (phase == PHASES.index("skill")) & (np.diff(phase, prepend=0) != 0)
    retries = t[np.flatnonzero(resumed & (attempt > 0))]  # where each retried skill begins
    recovery = phase == PHASES.index("recovery")  # the move and the wait before a retry
    for ax, mod in zip(axes, mods, strict=False):
        ax.plot(t, log[f"gmr/{mod}/D_M"], color="tab:blue", lw=1.2, label="$D_M$")
        ax.plot(t, log[f"gmr/{mod}/D_max"], color="black", lw=1.0, ls="--", label="$D_{M,max}^k$")
        ax.set_ylabel(f"{mod}\n$D_M$")
        ax.set_yscale("log")
        ax.legend(loc="upper left", fontsize=7)
    gt = log["ground_truth"]
    for ax, method in zip(axes[len(mods) :], methods, strict=True):
        conf_key = f"{method}/confidence"
        if conf_key in log:
            ax.plot(t, log[conf_key], color="magenta", lw=1.0, label="confidence")
        ax.step(
            t,
            log[f"pred/{method}"].astype(float),
            where="post",
            color="green",
            lw=1.5,
            label="prediction",
        )
        ax.step(t, gt, where="post", color="red", lw=1.0, label="ground truth")
        if method == "moe" and "moe/unfamiliar" in log:  # a setup new to the models
            ax.step(t, log["moe/unfamiliar"], where="post", color="tab:orange", lw=1.2,
                    ls="--", label="unfamiliar")  # fmt: skip
        ax.set_ylim(-0.1, 1.1)
        ax.set_ylabel(method.upper() if method != "moe" else "MoE")
        ax.legend(loc="upper left", fontsize=7)
    for ax in axes:
        for x in reactions:
            ax.axvline(x, color="gray", ls=":", lw=1.2)
        for x in retries:
            ax.axvline(x, color="tab:orange", ls="-.", lw=1.0)
        if recovery.any():
            ax.fill_between(
                t,
                0,
                1,
                where=recovery,
                color="tab:orange",
                alpha=0.12,
                lw=0,
                transform=ax.get_xaxis_transform(),
            )
        skill_changes = t[np.flatnonzero(np.diff(log["skill"]) != 0) + 1]
        for x in skill_changes:
            ax.axvline(x, color="lightgray", lw=0.8)
    axes[-1].set_xlabel("time (s)")
    title = path.stem + ("  (dotted: supervisor acted)" if reaction is not None else "")
    if len(retries):
        title += f"  ({len(retries)} retr{'y' if len(retries) == 1 else 'ies'}: dash-dotted)"
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out = out or path.with_suffix(".png")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
