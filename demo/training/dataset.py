"""The VLM's dataset: episodes' arrays and labels, the ``--dataset`` file, the training arrays.

An episode (one simulated execution, :func:`demo.training.collect.collect_vlm_episodes`) is a
dict of per-frame arrays and lists (``frames``, ``labels``, ``progress``; ``texts``,
``skills``) and the GMR's calibration rows (``gmr``: one ``(margin, verdict, ground truth)``
row per monitor tick). A frame whose state the camera cannot show is stored with the label
:data:`UNLABELLED`: it stays in the file and is left out of training.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from detectors import CLASS_NAMES

_FRAME_ARRAYS = ("frames", "labels", "progress")  # one entry per camera frame
_EPISODE_ARRAYS = (*_FRAME_ARRAYS, "gmr")  # "gmr": one row per monitor tick
_EPISODE_LISTS = ("texts", "skills")  # one entry per camera frame
UNLABELLED = -1  # a dataset label: the frame cannot show its state (left out of training)


def label_index(label: str | None) -> int:
    """A frame's label as stored in the VLM dataset: its class index, or ``UNLABELLED``."""
    return UNLABELLED if label is None else CLASS_NAMES.index(label)


def labelled(episode: dict) -> dict:
    """A dataset episode without its unlabelled frames (its per-frame arrays and lists; the
    GMR's rows are per monitor tick and stay)."""
    keep = episode["labels"] != UNLABELLED
    out = dict(episode)
    for key in _FRAME_ARRAYS:
        out[key] = episode[key][keep]
    for key in _EPISODE_LISTS:
        out[key] = [v for v, k in zip(episode[key], keep, strict=True) if k]
    return out


def unlabelled_frames(episodes: list[dict]) -> int:
    """How many frames of ``episodes`` are unlabelled (and so left out of training)."""
    return sum(int((e["labels"] == UNLABELLED).sum()) for e in episodes)


def write_dataset(path: Path, episodes: list[dict]) -> None:
    """The VLM-data episodes as one ``.npz`` (arrays per episode, keyed ``KEY/i``)."""
    arrays = {}
    for i, e in enumerate(episodes):
        for key in _EPISODE_ARRAYS:
            arrays[f"{key}/{i}"] = e[key]
        for key in _EPISODE_LISTS:
            arrays[f"{key}/{i}"] = np.asarray(e[key], dtype=str)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, episodes=len(episodes), **arrays)


def read_dataset(path: Path) -> list[dict]:
    """The VLM-data episodes of a file :func:`write_dataset` wrote (``train --dataset``)."""
    with np.load(path) as data:
        n = int(data["episodes"])
        return [
            {
                **{key: data[f"{key}/{i}"] for key in _EPISODE_ARRAYS},
                **{key: data[f"{key}/{i}"].tolist() for key in _EPISODE_LISTS},
            }
            for i in range(n)
        ]


@dataclass(frozen=True)
class TrainingFrames:
    """Labelled episodes' frames concatenated in episode order, as the VLM trains on them.

    Attributes:
        frames: ``(N, H, W, 3)`` uint8 camera frames.
        labels: ``(N,)`` class indices into :data:`detectors.CLASS_NAMES`.
        texts: The skill description each frame was shown with.
        episode_ids: ``(N,)`` each frame's episode: the validation split is by episode.
    """

    frames: np.ndarray
    labels: np.ndarray
    texts: list[str]
    episode_ids: np.ndarray

    @classmethod
    def of(cls, episodes: list[dict]) -> TrainingFrames:
        """The frames of ``episodes`` (already :func:`labelled`)."""
        return cls(
            frames=np.concatenate([e["frames"] for e in episodes]),
            labels=np.concatenate([e["labels"] for e in episodes]),
            texts=[t for e in episodes for t in e["texts"]],
            episode_ids=np.concatenate(
                [np.full(len(e["labels"]), i) for i, e in enumerate(episodes)]
            ),
        )

    def label_counts(self) -> dict[str, int]:
        """Frames per class, by class name."""
        return {c: int((self.labels == i).sum()) for i, c in enumerate(CLASS_NAMES)}
