"""``moe-demo ood LOG.npz...``: how unfamiliar the VLM found each run's frames, and who decided.

Every episode log of a VLM with a feature density carries ``vlm/ood`` per tick (the frame's
squared Mahalanobis distance to the nearest training class over the 99th percentile of held-out
frames: 1 is as unusual as the most unusual 1 % of frames like the training data; the verdict
holds between frames, and so does the ratio; a VLM with a pixel density too logs the larger of
its two ratios there, and the pixel one as ``vlm/ood_pixel``). Per scenario (logs grouped by
the name before ``_ep``), this reports the ratio's median and 95th percentile over the closed-
loop runs' ticks, the share of ticks past the band where the VLM's confidence starts to fall
(``full``) and where it is gone (``zero``), and the share of ticks each expert decided (the
more confident one, the VLM on ties: winner-takes-all in the shipped tie order).
"""

from __future__ import annotations

import re
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path

import numpy as np

# demo/runner.py's log names: SCENARIO_epNNN_POLICY on the dev split, SCENARIO_test_epNNN_POLICY
# on the test split.
_EPISODE = re.compile(r"^(?P<scenario>.+?)(_test)?_ep\d+_(?P<policy>[a-z]+)$")


def _group(path: Path) -> tuple[str, str] | None:
    match = _EPISODE.match(path.stem)
    if match is None:
        return None
    return match["scenario"], match["policy"]


def ood_summary(paths: Iterable[Path], band: tuple[float, float] = (1.0, 2.0)) -> list[dict]:
    """Per scenario, over its closed-loop logs (policy other than ``none``): ticks with an OOD
    ratio, its median and 95th percentile, the shares past ``band``, and the deciders."""
    ratios: dict[str, list[np.ndarray]] = defaultdict(list)
    scenes: dict[str, list[np.ndarray]] = defaultdict(list)  # vlm/ood_scene, where a log has it
    deciders: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    runs: dict[str, int] = defaultdict(int)
    for path in paths:
        group = _group(Path(path))
        if group is None or group[1] == "none":
            continue
        scenario = group[0]
        with np.load(path) as log:
            runs[scenario] += 1
            if "vlm/ood" in log.files:
                r = log["vlm/ood"]
                ratios[scenario].append(r[np.isfinite(r)])
            if "vlm/ood_scene" in log.files:
                r = log["vlm/ood_scene"]
                scenes[scenario].append(r[np.isfinite(r)])
            if "vlm/confidence" in log.files and "gmr/confidence" in log.files:
                # Winner-takes-all with the VLM first on ties (the shipped tie order).
                vlm, gmr = log["vlm/confidence"], log["gmr/confidence"]
                ticks = np.isfinite(vlm) & np.isfinite(gmr)
                deciders[scenario]["vlm"] += int(np.sum(ticks & (vlm >= gmr)))
                deciders[scenario]["gmr"] += int(np.sum(ticks & (vlm < gmr)))
    rows = []
    for scenario in sorted(runs):
        r = np.concatenate(ratios[scenario]) if ratios[scenario] else np.zeros(0)
        scene = np.concatenate(scenes[scenario]) if scenes[scenario] else np.zeros(0)
        decided = deciders[scenario]
        total = sum(decided.values())
        rows.append(
            {
                "scenario": scenario,
                "runs": runs[scenario],
                "ticks": int(len(r)),
                "median": float(np.median(r)) if len(r) else float("nan"),
                "p95": float(np.quantile(r, 0.95)) if len(r) else float("nan"),
                "past_full": float(np.mean(r > band[0])) if len(r) else float("nan"),
                "past_zero": float(np.mean(r >= band[1])) if len(r) else float("nan"),
                # ticks whose scene ratio (the skill's frames' median so far) passes the band's
                # start: where the scene, not the frame, takes the VLM's weight
                "scene_past_full": float(np.mean(scene > band[0])) if len(scene) else float("nan"),
                "decided": {k: v / total for k, v in sorted(decided.items())} if total else {},
            }
        )
    return rows


def ood_table(rows: list[dict]) -> str:
    lines = [
        f"{'scenario':<40}  {'runs':>4}  {'median':>6}  {'p95':>6}  {'>1':>6}  {'>=2':>6}  "
        f"{'scene>1':>7}  decided",
        f"{'-' * 40}  {'-' * 4}  {'-' * 6}  {'-' * 6}  {'-' * 6}  {'-' * 6}  {'-' * 7}  {'-' * 7}",
    ]
    for row in rows:
        decided = ", ".join(f"{k} {v:.0%}" for k, v in row["decided"].items())
        scene = row.get("scene_past_full", float("nan"))
        scene_text = "-" if np.isnan(scene) else f"{scene:.1%}"
        lines.append(
            f"{row['scenario']:<40}  {row['runs']:>4}  {row['median']:>6.2f}  {row['p95']:>6.2f}"
            f"  {row['past_full']:>6.1%}  {row['past_zero']:>6.1%}  {scene_text:>7}  {decided}"
        )
    return "\n".join(lines)
