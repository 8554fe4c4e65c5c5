"""``python -m demo.recalibrate_gmr TASK [--write]``: fit a task's GMR alpha again, as ``train``.

``moe-demo train`` fits the GMR's confidence scale alpha (paper eq. 5) on the VLM's validation
episodes, from one (margin, verdict, truth) row per monitor tick. Until 6860a05 those rows came
from a GMR expert that had crossed into a worker process by pickle and conditioned every tick
on a zero input, so the shipped alphas were fitted on wrong rows. This command re-simulates
exactly those validation episodes (the training stream's seeds, the task's VLM-data
scenarios, the shipped DMPs and GMR; no VLM training), fits alpha by the same rule
(:func:`demo.training._calibrate_gmr`: applied only where it lowers the held-out ECE, else 2)
and prints the result. ``--write`` puts it into ``models/TASK`` (``gmr.npz``'s alpha,
alpha_normal and provenance, ``calibration.json``'s ``gmr`` block, ``provenance.json``'s
``gmr_alpha`` and ``gmr_alpha_normal``, ``monitor.json``'s ``alpha`` and ``alpha_normal``), which
changes what the monitor's fusion does: rerun the task's figures afterwards.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from demo.models import load_dmps, models_dir
from demo.monitor_manifest import write_manifest
from demo.scenario import nominal_scenario
from demo.task import load_task
from demo.training import (
    _calibrate_gmr,
    _map,
    _vlm_episode,
    gmr_calibration_summary,
    vlm_data_jobs,
    vlm_train_seed,
)
from detectors import VLMTrainConfig, save_gmr_expert
from detectors.io import load_gmr_expert
from detectors.vlm_train import split_by_episode


def validation_episodes(task, directory, gmr, workers: int = 2) -> list[dict]:
    """The VLM's validation episodes of ``task`` simulated again, as ``train`` made them: the
    task's VLM-data scenarios on the training stream's seeds, the split ``train_vlm`` draws
    (whole episodes, the training seed), the DMPs in ``directory``; ``gmr`` records its rows."""
    dmps = load_dmps(directory / "dmps.json", task.name)
    jobs = vlm_data_jobs(task, dmps, gmr)
    _, val = split_by_episode(
        np.arange(len(jobs)), VLMTrainConfig().val_fraction, vlm_train_seed(task)
    )
    val_jobs = [jobs[i] for i in np.flatnonzero(val)]
    return _map(_vlm_episode, val_jobs, workers, "validation episodes", False)


def recalibrate(task_name: str, workers: int = 2, write: bool = False) -> dict:
    """The GMR calibration ``train`` computes for the shipped models of ``task_name``."""
    task = load_task(task_name)
    directory = models_dir(task_name)
    gmr = load_gmr_expert(directory / "gmr.npz")
    episodes = validation_episodes(task, directory, gmr, workers)
    calibration = _calibrate_gmr(gmr, [e["gmr"] for e in episodes])
    if write:
        cal_path, prov_path = directory / "calibration.json", directory / "provenance.json"
        cal = json.loads(cal_path.read_text())
        cal["gmr"] = calibration
        cal_path.write_text(json.dumps(cal, indent=1) + "\n")
        prov = json.loads(prov_path.read_text())
        prov["gmr_alpha"], prov["gmr_alpha_normal"] = gmr.alpha, gmr.alpha_normal
        prov_path.write_text(json.dumps(prov, indent=1, default=str))
        save_gmr_expert(
            gmr,
            directory / "gmr.npz",
            {**gmr.provenance, "gmr_alpha": gmr.alpha, "gmr_alpha_normal": gmr.alpha_normal},
        )
        write_manifest(task, nominal_scenario(task_name), directory)  # it states alpha too
    return calibration


def task_command_arguments(
    prog: str, description: str, write_help: str, argv: list[str] | None
) -> argparse.Namespace:
    """``TASK [--workers N] [--write]``, the arguments of the commands that measure a shipped
    model directory's calibration again (this one and :mod:`demo.recheck_vlm_expert`)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("task")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write", action="store_true", help=write_help)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = task_command_arguments(
        "python -m demo.recalibrate_gmr", __doc__, "write the result into models/TASK", argv
    )
    c = recalibrate(args.task, args.workers, args.write)
    print(
        f"{args.task}: GMR verdicts right on {100 * c['verdicts_right']:.1f} % of "
        f"{c['ticks']} validation ticks; {gmr_calibration_summary(c)}"
        + ("" if args.write else " (nothing written; --write applies it)")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
