"""What a run keeps and renders beyond its records, and which extra runs it makes.

One frozen value, built once by the command line and passed down whole (suite -> pair ->
episode -> rollout): a new option is one field here, read where it takes effect.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class RunOptions:
    """Options of a run that leave its episodes unchanged (the log is the same with or without).

    Attributes:
        log_dir: Write each run's ``.npz`` log here (None: no logs).
        log_frames: Keep every frame the monitor saw and the run's monitor settings in the log,
            for ``moe-demo replay``.
        keep_frames: Keep the monitor's camera frames in memory (a video of the run).
        presentation_fps: Also render the wide presentation view at this rate (frames/s), for
            the demo video (:mod:`demo.run.presentation`).
        oracle_latency: s; also run each episode closed loop with the oracle expert alone,
            firing this long after the ground-truth onset (:mod:`demo.run.oracle`).
        ponr: Also find each harm-bound pair's point of no return and the monitor's margin
            against it (added by the suite, :mod:`demo.bounds.ponr`).
    """

    log_dir: Path | None = None
    log_frames: bool = False
    keep_frames: bool = False
    presentation_fps: float | None = None
    oracle_latency: float | None = None
    ponr: bool = False

    @property
    def keeps_frames(self) -> bool:
        """Whether the recorder must hold the camera frames (a video or a replayable log)."""
        return self.keep_frames or self.log_frames
