"""``--video PATH``: an MP4 of the camera with the monitor's state drawn over it."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np


def write_video(
    path: Path,
    frames: list[tuple[int, np.ndarray]],
    log: dict[str, np.ndarray],
    skills: list[str],
    fps: float,
    harm: Sequence[tuple[str, str]] = (),
    scale: int = 4,
) -> Path:
    """Frames ``[(tick, rgb)]`` with skill, progress, confidences, decision and the world's
    harm figures ``[(name, unit)]`` as logged (``world/NAME``, e.g. ml spilled)."""
    if not frames:
        raise ValueError("no frames to write: the episode had no camera frames")
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0][1].shape[:2]
    size = (w * scale, h * scale + 60)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    font = cv2.FONT_HERSHEY_SIMPLEX
    try:
        for tick, rgb in frames:
            img = cv2.resize(rgb, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
            canvas = np.zeros((size[1], size[0], 3), np.uint8)
            canvas[: h * scale] = img[:, :, ::-1]

            def value(key: str, tick: int = tick) -> float:
                return float(log[key][tick]) if key in log else float("nan")

            skill = skills[int(value("skill"))]
            alarm = value("moe/anomaly") > 0.5
            figures = "  ".join(f"{n} {value('world/' + n):.1f} {u}" for n, u in harm)
            lines = [
                f"t {value('t'):5.2f}s  {skill}  progress {value('progress'):.2f}",
                f"C gmr {value('gmr/confidence'):.2f}  vlm {value('vlm/confidence'):.2f}  "
                + figures,
            ]
            for i, text in enumerate(lines):
                cv2.putText(
                    canvas,
                    text,
                    (4, h * scale + 18 + 20 * i),
                    font,
                    0.45,
                    (255, 255, 255),
                    1,
                    cv2.LINE_AA,
                )
            label = "ANOMALY" if alarm else "nominal"
            colour = (0, 0, 255) if alarm else (0, 200, 0)
            cv2.putText(canvas, label, (4, 18), font, 0.6, colour, 2, cv2.LINE_AA)
            writer.write(canvas)
    finally:
        writer.release()
    return path
