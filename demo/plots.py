"""``moe-demo plot EPISODE.npz``: a picture like the paper's Fig. 3.

Rows: for each GMR output modality, the Mahalanobis distance against its threshold; then for
GMR, VLM and the MoE, the confidence and the filtered prediction against the ground truth. A
dashed line marks where the supervisor acted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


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
    reaction = t[np.argmax(log["phase"] == 1)] if np.any(log["phase"] == 1) else None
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
        ax.set_ylim(-0.1, 1.1)
        ax.set_ylabel(method.upper() if method != "moe" else "MoE")
        ax.legend(loc="upper left", fontsize=7)
    for ax in axes:
        if reaction is not None:
            ax.axvline(reaction, color="gray", ls=":", lw=1.2)
        skill_changes = t[np.flatnonzero(np.diff(log["skill"]) != 0) + 1]
        for x in skill_changes:
            ax.axvline(x, color="lightgray", lw=0.8)
    axes[-1].set_xlabel("time (s)")
    title = path.stem + ("  (dotted: supervisor acted)" if reaction is not None else "")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out = out or path.with_suffix(".png")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
