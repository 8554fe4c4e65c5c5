"""Run ``python -m tools.frame_strip LOG.npz... --skill NAME --progress P1,P2,... --out PNG``
when the VLM misjudges a skill in some episodes and you want to see what its camera showed:
the frames at chosen points of the skill, episodes side by side, each with the VLM's verdict
(e.g. a half-full pour into an opaque glass and into a clear one: does the camera see the
juice?).

One row per episode log (logs keep their frames by default: ``moe-demo run --out DIR``), one
picture per requested progress of the named skill: the first camera frame at or after that
progress, enlarged, with the progress, the juice in the glass where the world logs it, and the
VLM's most probable state with its probability.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

STATES = ("pre", "effect", "unsatisfied")
SCALE = 2.5  # enlargement of the 80 px frames
BLACK = (0, 0, 0)


def frame_at(log, skill: str, progress: float) -> tuple[int, int]:
    """Index into ``log['frames']`` of the first frame of ``skill`` at or after ``progress``,
    and the monitor tick it belongs to.

    Raises:
        ValueError: The log has no frames, or none of the skill that late.
    """
    if "frames" not in log.files:
        raise ValueError("the log has no frames: run it with `moe-demo run --out DIR`")
    names = [str(s) for s in log["skill_names"]]
    if skill not in names:
        raise ValueError(f"no skill {skill!r} in the log (it has {', '.join(names)})")
    index = names.index(skill)
    for i, tick in enumerate(log["frame_tick"]):
        if log["skill"][tick] == index and log["progress"][tick] >= progress:
            return i, int(tick)
    raise ValueError(f"no frame of {skill} at progress {progress} or later")


def caption(log, tick: int, progress: float) -> tuple[str, str]:
    """Top and bottom captions: progress (and ml in the glass), the VLM's verdict."""
    top = f"p {progress:.2f}"
    if "world/glass_ml" in log.files:
        top += f" {log['world/glass_ml'][tick]:.0f} ml"
    probs = {s: float(log[f"vlm/p_{s}"][tick]) for s in STATES if f"vlm/p_{s}" in log.files}
    if not probs or not all(np.isfinite(list(probs.values()))):
        return top, "VLM -"
    best = max(probs, key=probs.get)
    return top, f"VLM {best} {probs[best]:.2f}"


def strip(log, skill: str, progresses: Sequence[float], label: str) -> np.ndarray:
    """One labelled row of enlarged frames (BGR uint8)."""
    pictures = []
    for p in progresses:
        i, tick = frame_at(log, skill, p)
        frame = log["frames"][i]
        size = (round(frame.shape[1] * SCALE), round(frame.shape[0] * SCALE))
        img = cv2.cvtColor(
            cv2.resize(frame, size, interpolation=cv2.INTER_NEAREST), cv2.COLOR_RGB2BGR
        )
        top, bottom = caption(log, tick, p)
        cv2.putText(img, top, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, BLACK, 1)
        cv2.putText(img, bottom, (4, size[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45, BLACK, 1)
        pictures.append(img)
    row = np.hstack(pictures)
    bar = np.full((22, row.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, BLACK, 1)
    return np.vstack([bar, row])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.frame_strip", description=__doc__)
    parser.add_argument("logs", nargs="+", type=Path, help="episode logs with frames (.npz)")
    parser.add_argument("--skill", required=True, help="skill name, e.g. pour")
    parser.add_argument("--progress", required=True, help="comma-separated, e.g. 0.3,0.6,0.9")
    parser.add_argument("--labels", help="comma-separated row labels (default: the file names)")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    args = parser.parse_args(argv)
    try:
        progresses = [float(p) for p in args.progress.split(",")]
    except ValueError:
        parser.error(f"--progress {args.progress!r}: give numbers separated by commas")
    labels = args.labels.split(",") if args.labels else [p.name for p in args.logs]
    if len(labels) != len(args.logs):
        parser.error(f"--labels: {len(labels)} labels for {len(args.logs)} logs")
    rows = []
    for path, label in zip(args.logs, labels, strict=True):
        try:
            with np.load(path, allow_pickle=False) as log:
                rows.append(strip(log, args.skill, progresses, label))
        except (OSError, ValueError) as err:
            print(f"{path}: {err}")
            return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), np.vstack(rows))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
