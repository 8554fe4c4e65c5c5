"""``--video PATH``: an MP4 of the presentation camera with the monitor's view and state on it.

Each video frame is a presentation frame (:mod:`demo.run.presentation`, 640x480) with

* the monitor's own camera inset in the bottom right corner: the latest frame it saw at or
  before that tick, upscaled 2x (nearest neighbour, so its pixels are the monitor's), framed
  and labelled;
* a band along the top: sim time, skill and progress; the supervisor's phase (orange while
  it reacts), the try (``attempt`` column, when the log has one) and the harm figures; each
  expert's confidence;
* the decision in the top right corner: ANOMALY (red) if ``moe/anomaly`` was set at any tick
  since the previous video frame, else UNFAMILIAR (orange) if ``moe/unfamiliar`` was (a setup
  new to the models, :mod:`detectors.competence`), else nominal (green); below it the first
  alarm's time.

Everything drawn comes from the episode's log (:mod:`demo.run.recorder`), by tick index.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from demo.run.presentation import FPS, VideoFrames
from demo.run.recorder import PHASES

EXPERTS = ("gmr", "vlm", "oracle")  # the confidence columns shown, when logged
INSET_SCALE = 2
BORDER = 2  # px around the inset
MARGIN = 10  # px between the inset and the picture's edges
BAND = 84  # px, the height of the text band along the top
FONT = cv2.FONT_HERSHEY_SIMPLEX
WHITE, GREY = (255, 255, 255), (200, 200, 200)
RED, GREEN, ORANGE = (40, 40, 230), (60, 190, 60), (0, 160, 255)  # BGR


@dataclass(frozen=True)
class Overlay:
    """What a video frame shows of the log at one tick."""

    t: float  # s
    skill: str
    progress: float
    phase: str
    confidences: dict[str, float]  # expert -> C (NaN: abstained at this tick)
    anomaly: bool | None  # the filtered MoE decision; None without a monitor
    first_alarm_t: float | None  # s, the first tick whose decision was an anomaly, if any yet
    harm: tuple[tuple[str, float, str], ...]  # (name, value, unit)
    attempt: int | None = None  # 0 for the first try; None when the log has no such column
    unfamiliar: bool = False  # the setup confirmed new to the models (no anomaly)


def overlay_at(
    log: dict[str, np.ndarray],
    tick: int,
    skills: Sequence[str],
    harm: Sequence[tuple[str, str]] = (),
    since: int | None = None,
) -> Overlay:
    """The overlay of ``tick`` from the episode's log; harm figures ``[(name, unit)]`` are read
    from the ``world/NAME`` columns. The decision is an anomaly if it was at any tick after
    ``since`` (the previous video frame's tick) up to ``tick``: a video frame stands for those
    ticks, and an alarm of a few ticks shows in the video."""

    def value(key: str) -> float:
        return float(log[key][tick]) if key in log else float("nan")

    phase = value("phase")
    alarms = np.flatnonzero(log["moe/anomaly"][: tick + 1] > 0.5) if "moe/anomaly" in log else []
    first = since + 1 if since is not None else tick
    return Overlay(
        t=value("t"),
        skill=skills[int(value("skill"))],
        progress=value("progress"),
        phase=PHASES[int(phase)] if np.isfinite(phase) else "",
        confidences={e: value(f"{e}/confidence") for e in EXPERTS if f"{e}/confidence" in log},
        anomaly=bool(len(alarms) and alarms[-1] >= first) if "moe/anomaly" in log else None,
        first_alarm_t=float(log["t"][alarms[0]]) if len(alarms) else None,
        harm=tuple((name, value(f"world/{name}"), unit) for name, unit in harm),
        attempt=int(value("attempt")) if "attempt" in log else None,
        unfamiliar=bool(
            "moe/unfamiliar" in log and (log["moe/unfamiliar"][first : tick + 1] > 0.5).any()
        ),
    )


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float, colour, thick=1):
    cv2.putText(img, text, org, FONT, scale, colour, thick, cv2.LINE_AA)


def _harm_label(name: str, unit: str) -> str:
    """``spilled_ml`` in ml -> ``spilled``; ``peak_force`` -> ``peak force``."""
    return name.removesuffix(f"_{unit}").replace("_", " ")


def inset_box(picture_shape: tuple[int, ...], inset_shape: tuple[int, ...]) -> tuple[int, int]:
    """Top-left corner (row, column) of the upscaled inset's pixels in the picture."""
    h, w = picture_shape[:2]
    ih, iw = inset_shape[0] * INSET_SCALE, inset_shape[1] * INSET_SCALE
    return h - MARGIN - BORDER - ih, w - MARGIN - BORDER - iw


def compose_frame(picture: np.ndarray, inset: np.ndarray | None, overlay: Overlay) -> np.ndarray:
    """One video frame (BGR uint8, the picture's size) from a presentation frame and the
    monitor's frame (both RGB; None: no inset) with the overlay drawn on."""
    canvas = np.ascontiguousarray(picture[:, :, ::-1])
    h, w = canvas.shape[:2]
    band = canvas[:BAND]
    band[:] = (band * 0.3).astype(np.uint8)  # a darkened band, the scene still shows through
    if inset is not None:
        top, left = inset_box(canvas.shape, inset.shape)
        ih, iw = inset.shape[0] * INSET_SCALE, inset.shape[1] * INSET_SCALE
        cv2.rectangle(
            canvas,
            (left - BORDER, top - BORDER),
            (left + iw + BORDER - 1, top + ih + BORDER - 1),
            WHITE,
            -1,
        )
        big = cv2.resize(inset, (iw, ih), interpolation=cv2.INTER_NEAREST)
        canvas[top : top + ih, left : left + iw] = big[:, :, ::-1]
        label = f"monitor camera {inset.shape[1]}x{inset.shape[0]}"
        (tw, th), _ = cv2.getTextSize(label, FONT, 0.45, 1)
        y = top - BORDER - 6
        cv2.rectangle(canvas, (left - BORDER, y - th - 6), (left + tw + 6, y + 4), (0, 0, 0), -1)
        cv2.putText(canvas, label, (left + 2, y), FONT, 0.45, WHITE, 1, cv2.LINE_AA)

    o = overlay
    head = f"t {o.t:5.2f} s   {o.skill}   progress {o.progress:.2f}"
    _text(canvas, head, (10, 24), 0.65, WHITE, 2)
    state = [f"phase {o.phase}"] + ([f"try {o.attempt + 1}"] if o.attempt is not None else [])
    state += [f"{_harm_label(n, u)} {v:.1f} {u}" for n, v, u in o.harm]
    _text(canvas, "   ".join(state), (10, 48), 0.55, ORANGE if o.phase == "reaction" else GREY)
    if o.confidences:
        parts = [f"{e} {'--' if np.isnan(c) else f'{c:.2f}'}" for e, c in o.confidences.items()]
        _text(canvas, "confidence   " + "   ".join(parts), (10, 72), 0.55, GREY)
    if o.anomaly is not None:
        label, colour = ("ANOMALY", RED) if o.anomaly else ("nominal", GREEN)
        if not o.anomaly and o.unfamiliar:
            label, colour = "UNFAMILIAR", ORANGE
        (tw, th), _ = cv2.getTextSize(label, FONT, 0.9, 2)
        x0, y0 = w - tw - 24, 12
        cv2.rectangle(canvas, (x0 - 8, y0), (w - 14, y0 + th + 16), colour, -1)
        cv2.putText(canvas, label, (x0, y0 + th + 8), FONT, 0.9, WHITE, 2, cv2.LINE_AA)
    if o.first_alarm_t is not None:
        text = f"first alarm {o.first_alarm_t:.2f} s"
        (tw, _), _ = cv2.getTextSize(text, FONT, 0.55, 1)
        _text(canvas, text, (w - tw - 14, 72), 0.55, (90, 90, 255))
    return canvas


def video_fps(log: dict[str, np.ndarray], ticks: Sequence[int]) -> float:
    """Frames per simulated second of frames at ``ticks`` (the monitor's tick can round the
    presentation camera's period up, e.g. 12.5 fps on 20 Hz ticks is 10 fps)."""
    if len(ticks) < 2 or "t" not in log:
        return FPS
    return float(1.0 / np.median(np.diff(log["t"][np.asarray(ticks)])))


def write_video(
    path: Path,
    frames: VideoFrames,
    log: dict[str, np.ndarray],
    skills: Sequence[str],
    harm: Sequence[tuple[str, str]] = (),
    fps: float | None = None,
) -> Path:
    """Write the episode's MP4: one frame per presentation frame, in real (simulated) time
    (``fps`` None: the presentation frames' own rate).

    Args:
        frames: The episode's presentation and monitor frames (``run_episode``).
        log: Its per-tick log.
        skills: The task's skill ids (the ``skill`` column's index).
        harm: The world's harm figures ``[(name, unit)]`` to show.

    Raises:
        ValueError: No presentation frames (run the episode with ``presentation_fps``).
    """
    if not frames.presentation:
        raise ValueError("no presentation frames to write: run the episode with presentation_fps")
    path.parent.mkdir(parents=True, exist_ok=True)
    ticks = [tick for tick, _ in frames.presentation]
    fps = video_fps(log, ticks) if fps is None else fps
    h, w = frames.presentation[0][1].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    monitor_ticks = [tick for tick, _ in frames.monitor]
    previous = None
    try:
        for tick, picture in frames.presentation:
            k = bisect.bisect_right(monitor_ticks, tick) - 1  # the latest at or before the tick
            inset = frames.monitor[k][1] if k >= 0 else None
            overlay = overlay_at(log, tick, skills, harm, since=previous)
            writer.write(compose_frame(picture, inset, overlay))
            previous = tick
    finally:
        writer.release()
    return path
