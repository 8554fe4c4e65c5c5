"""Run ``python -m tools.label_audit TASK DATASET`` when a trained VLM calls frames of nominal
runs wrong (e.g. ``unsatisfied`` late in good pours) and you want to know whether its training
labels are the cause: it reports where the labels of a VLM dataset kept by
``moe-demo train TASK --dataset FILE`` contradict frames that look alike.

A nominal pour's frames are all labelled ``pre`` or ``effect``
(:func:`robots.pouring.labels.vlm_label`).
If an anomaly episode has frames that look like a good pour's (a few drips on the table, a
glass pushed 2 cm) but are labelled ``unsatisfied`` from simulator state, the network is
taught two answers for one picture. The audit measures that:

1. per skill and progress decile of the nominal episodes, the labels and what the model
   predicts (the error shows as predicted classes no frame there is labelled with);
2. for the nominal frames the model gets wrong, the scenario of the nearest frame (pixel L2 on
   [0, 1] RGB) that carries the wrongly predicted label, and that distance against the
   distance to the nearest nominal frame of another episode: a conflicting frame nearer than
   the nominal episodes are to each other is one the camera cannot tell apart.

Every number comes from the dataset and the model; nothing is simulated.
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from demo.config.task import load_task
from demo.training.dataset import labelled, read_dataset
from demo.training.plan import vlm_data_plan
from detectors.vlm_model import VLMModel

LATE = 0.5  # progress from which a frame counts as the skill's late part


def nearest(
    queries: np.ndarray, pool: np.ndarray, chunk: int = 512
) -> tuple[np.ndarray, np.ndarray]:
    """For each row of ``queries`` (N, D), the index of its nearest row of ``pool`` (M, D)
    and the Euclidean distance to it."""
    q = np.asarray(queries, np.float32)
    p = np.asarray(pool, np.float32)
    p2 = (p * p).sum(1)
    index = np.empty(len(q), int)
    dist = np.empty(len(q))
    for s in range(0, len(q), chunk):
        block = q[s : s + chunk]
        d2 = (block * block).sum(1)[:, None] - 2.0 * block @ p.T + p2[None]
        index[s : s + chunk] = d2.argmin(1)
        dist[s : s + chunk] = np.sqrt(np.maximum(d2.min(1), 0.0))
    return index, dist


def conflicts(
    wrong: np.ndarray,
    wrong_episode: np.ndarray,
    nominal: np.ndarray,
    nominal_episode: np.ndarray,
    labelled: np.ndarray,
    labelled_scenario: Sequence[str],
) -> dict:
    """Where the wrongly predicted nominal frames' nearest conflicting neighbours come from.

    Args:
        wrong: (N, D) flattened nominal frames the model got wrong.
        wrong_episode: (N,) their episode indices.
        nominal: (M, D) every nominal frame of the same part of the skill.
        nominal_episode: (M,) their episode indices.
        labelled: (K, D) frames labelled with the class the model wrongly predicted.
        labelled_scenario: (K,) the scenario each of those comes from.

    Returns:
        ``by_scenario``: how many wrong frames have their nearest conflicting frame in each
        scenario; ``conflict_distance`` and ``nominal_distance``: the medians of the distance
        to it and to the nearest nominal frame of another episode.
    """
    if not len(wrong):
        return {
            "by_scenario": {},
            "conflict_distance": float("nan"),
            "nominal_distance": float("nan"),
        }
    index, conflict = nearest(wrong, labelled)
    own = np.empty(len(wrong))
    for i, (frame, episode) in enumerate(zip(wrong, wrong_episode, strict=True)):
        other = nominal_episode != episode
        own[i] = nearest(frame[None], nominal[other])[1][0]
    names = np.asarray(labelled_scenario)[index]
    return {
        "by_scenario": dict(Counter(names.tolist()).most_common()),
        "conflict_distance": float(np.median(conflict)),
        "nominal_distance": float(np.median(own)),
    }


def episode_scenarios(task) -> list[str]:
    """The scenario (file stem or ``training.vlm.scenes`` name) of each VLM-data episode, in
    the order training collects them."""

    return [name for name, _, n in vlm_data_plan(task) for _ in range(n)]


def _flat(frames: np.ndarray) -> np.ndarray:
    return frames.reshape(len(frames), -1).astype(np.float32) / 255.0


def audit(task, episodes: list[dict], model) -> list[str]:
    """The report's lines (see the module docstring)."""
    names = episode_scenarios(task)
    if len(names) != len(episodes):
        raise ValueError(
            f"the dataset holds {len(episodes)} episodes, the task file's plan {len(names)}: "
            "audit a dataset with the task file it was collected with"
        )

    episodes = [labelled(e) for e in episodes]  # frames that cannot show their state: no label
    per_frame = {
        key: np.concatenate([np.asarray(e[key]) for e in episodes])
        for key in ("frames", "labels", "skills", "progress")
    }
    texts = [t for e in episodes for t in e["texts"]]
    episode = np.concatenate([np.full(len(e["labels"]), i) for i, e in enumerate(episodes)])
    scenario = np.asarray(names)[episode]
    classes = list(model.class_names)
    predicted = model.predict_proba_batch(per_frame["frames"], texts).argmax(1)
    nominal = scenario == "nominal"
    lines = [
        f"labels / predicted per progress decile of the nominal episodes ({', '.join(classes)}):"
    ]
    for skill in dict.fromkeys(per_frame["skills"][nominal]):
        in_skill = nominal & (per_frame["skills"] == skill)
        for lo in np.arange(0.0, 1.0, 0.1):
            hi = lo + 0.1 if lo < 0.85 else 1.01
            sel = in_skill & (per_frame["progress"] >= lo) & (per_frame["progress"] < hi)
            if sel.any():
                lab = np.bincount(per_frame["labels"][sel], minlength=len(classes))
                pred = np.bincount(predicted[sel], minlength=len(classes))
                lines.append(
                    f"  {skill:<12} {lo:.1f}  labels {lab.tolist()}  predicted {pred.tolist()}"
                )
        late = in_skill & (per_frame["progress"] >= LATE)
        wrong = late & (predicted != per_frame["labels"])
        for c in np.unique(predicted[wrong]):
            w = wrong & (predicted == c)
            pool = ~nominal & (per_frame["labels"] == c) & (per_frame["skills"] == skill)
            result = conflicts(
                _flat(per_frame["frames"][w]),
                episode[w],
                _flat(per_frame["frames"][late]),
                episode[late],
                _flat(per_frame["frames"][pool]),
                scenario[pool],
            )
            lines.append(
                f"  {skill}, progress >= {LATE}: {int(w.sum())} of {int(late.sum())} nominal "
                f"frames called {classes[c]}; nearest {classes[c]} frame from "
                f"{result['by_scenario']}, "
                f"median distance {result['conflict_distance']:.2f} against "
                f"{result['nominal_distance']:.2f} to the nearest nominal frame of another episode"
            )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tools.label_audit", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("task", help="task name (scenarios/tasks/TASK.yaml)")
    parser.add_argument("dataset", type=Path, help="a VLM dataset from moe-demo train --dataset")
    parser.add_argument("--model", type=Path, help="the VLM file (default: models/TASK/vlm.pt)")
    args = parser.parse_args(argv)

    torch.set_num_threads(1)  # torch's default, one thread per core, spins against other jobs
    task = load_task(args.task)
    model = VLMModel.load(args.model or Path("models") / task.name / "vlm.pt")
    for line in audit(task, read_dataset(args.dataset), model):
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
