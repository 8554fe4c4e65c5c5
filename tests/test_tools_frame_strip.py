"""python -m tools.frame_strip: logged frames at given progress, with the VLM's verdict."""

from __future__ import annotations

import cv2
import numpy as np

from tools.frame_strip import SCALE, main

TICKS = 40  # two skills of 20 monitor ticks each, a frame every 4th tick


def _log(path, with_frames: bool = True) -> None:
    skill = np.repeat([0.0, 1.0], TICKS // 2)
    progress = np.tile(np.linspace(0.0, 0.95, TICKS // 2), 2)
    frame_tick = np.arange(0, TICKS, 4)
    frames = np.zeros((len(frame_tick), 80, 80, 3), np.uint8)
    frames[:, :, :, 0] = (frame_tick * 5)[:, None, None]  # each frame its own red level
    p_effect = np.where(progress > 0.5, 0.9, 0.1)
    data = {
        "skill": skill,
        "progress": progress,
        "skill_names": np.array(["approach", "pour"]),
        "vlm/p_pre": 1.0 - p_effect,
        "vlm/p_effect": p_effect,
        "vlm/p_unsatisfied": np.zeros(TICKS),
        "world/glass_ml": progress * 300.0,
    }
    if with_frames:
        data.update(frames=frames, frame_tick=frame_tick)
    np.savez(path, **data)


def test_one_row_per_log_one_picture_per_progress_from_the_named_skill(tmp_path):
    _log(tmp_path / "a.npz")
    _log(tmp_path / "b.npz")
    out = tmp_path / "strip.png"
    code = main(
        [
            str(tmp_path / "a.npz"),
            str(tmp_path / "b.npz"),
            "--skill",
            "pour",
            "--progress",
            "0.0,0.6",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    img = cv2.imread(str(out))
    size = round(80 * SCALE)
    assert img.shape == (2 * (22 + size), 2 * size, 3)
    # the pour's first frame is monitor tick 20 (red 100), the one at progress 0.6 tick 32
    # (red 160); the picture's middle pixel shows each frame's red level (BGR)
    assert img[22 + size // 2, size // 2, 2] == 100
    assert img[22 + size // 2, size + size // 2, 2] == 160


def test_a_log_without_frames_or_a_missing_skill_exits_2_naming_the_file(tmp_path, capsys):
    _log(tmp_path / "no_frames.npz", with_frames=False)
    out = str(tmp_path / "x.png")
    assert (
        main(
            [str(tmp_path / "no_frames.npz"), "--skill", "pour", "--progress", "0.5", "--out", out]
        )
        == 2
    )
    assert "no_frames.npz: the log has no frames" in capsys.readouterr().out
    _log(tmp_path / "a.npz")
    assert (
        main([str(tmp_path / "a.npz"), "--skill", "rotate", "--progress", "0.5", "--out", out]) == 2
    )
    assert "no skill 'rotate'" in capsys.readouterr().out
