"""``python -m demo.recheck_vlm_expert TASK [--write]``: the VLM expert's calibration again.

``moe-demo train`` measures the VLM *expert's* reliability (eqs. 6-7's confidence against
whether its verdict was right) on the VLM's validation episodes and keeps it in
``models/TASK/calibration.json`` (``vlm_expert``). This command simulates those episodes
again (:func:`demo.recalibrate_gmr.validation_episodes`; their labelled frames, no training),
runs the shipped VLM over their frames and measures the same block, with what later versions
of ``train`` add (the verdict's probability, eq. 6 without its ``1/|g|``;
:func:`detectors.vlm.verdict_probability`).
It prints the stored and the recomputed ECE side by side, so a mismatch shows at once, and
``--write`` replaces the block. Nothing the monitor does changes: this is a measurement.
"""

from __future__ import annotations

import json
import sys

from demo.models import models_dir
from demo.recalibrate_gmr import task_command_arguments, validation_episodes
from demo.task import load_task
from demo.training import _vlm_expert_reliability, labelled
from detectors import VLMModel


def recheck(task_name: str, workers: int = 2, write: bool = False) -> tuple[dict, dict]:
    """``(stored, recomputed)`` ``vlm_expert`` blocks of ``models/TASK/calibration.json``."""
    import torch

    torch.set_num_threads(1)  # the 2-core machine: one thread beside the simulation workers
    task = load_task(task_name)
    directory = models_dir(task_name)
    # Frames whose state a frame cannot show are left out, as train leaves them out.
    episodes = [labelled(e) for e in validation_episodes(task, directory, None, workers)]
    model = VLMModel.load(directory / "vlm.pt")
    block = _vlm_expert_reliability(model, task, episodes)
    cal_path = directory / "calibration.json"
    cal = json.loads(cal_path.read_text())
    stored = cal.get("vlm_expert") or {}
    if write:
        cal["vlm_expert"] = block
        cal_path.write_text(json.dumps(cal, indent=1) + "\n")
    return stored, block


def main(argv: list[str] | None = None) -> int:
    args = task_command_arguments(
        "python -m demo.recheck_vlm_expert", __doc__, "write the block into models/TASK", argv
    )
    stored, block = recheck(args.task, args.workers, args.write)
    was = stored.get("ece")
    print(
        f"{args.task}: VLM expert on {block['frames']} validation frames "
        f"({block['transition_frames']} in a two-state interval): eqs. 6-7's confidence ECE "
        f"{block['ece']:.4f} (stored: {'none' if was is None else f'{was:.4f}'}), with the OOD "
        f"weight {block['ece_with_ood']:.4f}; the verdict's probability "
        f"{block['ece_verdict_probability']:.4f}"
        + ("" if args.write else " (nothing written; --write keeps it)")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
