"""Evaluation metrics over episodes of per-tick boolean labels (True = anomaly).

Definitions follow ``docs/design.md`` ("Ground truth", "Metrics"). Every function takes
``truth`` and ``pred`` as sequences of per-episode 1-D boolean arrays of equal lengths. Fractions
are in [0, 1]; an undefined ratio (e.g. precision without any predicted anomaly) is 0, like
scikit-learn's ``zero_division=0``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "case_f1",
    "detection_delay",
    "early_warnings",
    "frame_scores",
    "runs_per_anomaly",
    "segmental_f1",
    "segments",
]


def _episodes(truth: Sequence, pred: Sequence) -> list[tuple[np.ndarray, np.ndarray]]:
    if len(truth) != len(pred):
        raise ValueError(f"{len(truth)} ground-truth episodes but {len(pred)} predicted ones")
    out = []
    for n, (t, p) in enumerate(zip(truth, pred, strict=True)):
        t, p = np.asarray(t, dtype=bool), np.asarray(p, dtype=bool)
        if t.ndim != 1 or t.shape != p.shape:
            raise ValueError(
                f"episode {n}: truth and pred must be 1-D of equal length, got "
                f"{t.shape} and {p.shape}"
            )
        out.append((t, p))
    return out


def _ratio(num: float, den: float) -> float:
    return float(num) / den if den > 0 else 0.0


def _f1(pre: float, rec: float) -> float:
    return 2.0 * pre * rec / (pre + rec) if pre + rec > 0 else 0.0


def frame_scores(truth: Sequence, pred: Sequence) -> dict:
    """Frame-wise accuracy, precision, recall and F1, pooled over all ticks of all episodes.

    Returns:
        ``{"acc", "pre", "rec", "f1"}``, fractions in [0, 1].
    """
    eps = _episodes(truth, pred)
    t = np.concatenate([e[0] for e in eps]) if eps else np.zeros(0, bool)
    p = np.concatenate([e[1] for e in eps]) if eps else np.zeros(0, bool)
    tp = int(np.sum(t & p))
    fp = int(np.sum(~t & p))
    fn = int(np.sum(t & ~p))
    tn = int(np.sum(~t & ~p))
    pre, rec = _ratio(tp, tp + fp), _ratio(tp, tp + fn)
    return {"acc": _ratio(tp + tn, t.size), "pre": pre, "rec": rec, "f1": _f1(pre, rec)}


def segments(labels: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True as ``(start, end)`` tick indices, ``end`` exclusive."""
    lab = np.asarray(labels, dtype=bool).astype(np.int8)
    d = np.diff(np.concatenate([[0], lab, [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _segment_counts(t: np.ndarray, p: np.ndarray, overlap: float) -> tuple[int, int, int]:
    """MS-TCN ``f_score`` for one episode: anomaly runs are segments, normal is background.

    Predicted segments are taken in time order; each is matched to the ground-truth segment of
    highest IoU; it is a TP if that IoU >= ``overlap`` and that segment is not yet matched, else a
    FP. Unmatched ground-truth segments are FNs. (For binary labels and ``overlap >= 0.5`` the
    best-IoU segment is the only one that can reach the threshold, so this equals matching with
    the best *unmatched* segment.)
    """
    gt, pr = segments(t), segments(p)
    hits = [False] * len(gt)
    tp = fp = 0
    for ps, pe in pr:
        best, best_iou = -1, -math.inf
        for j, (gs, ge) in enumerate(gt):
            inter = min(pe, ge) - max(ps, gs)
            union = max(pe, ge) - min(ps, gs)
            iou = inter / union  # negative when disjoint, as in MS-TCN
            if iou > best_iou:
                best, best_iou = j, iou
        if best >= 0 and best_iou >= overlap and not hits[best]:
            tp += 1
            hits[best] = True
        else:
            fp += 1
    return tp, fp, len(gt) - sum(hits)


def segmental_f1(truth: Sequence, pred: Sequence, overlap: float = 0.5) -> float:
    """Segmental F1@overlap (MS-TCN), TP/FP/FN summed over episodes.

    Args:
        truth: Per-episode ground truth.
        pred: Per-episode predictions.
        overlap: IoU threshold k in (0, 1].

    Returns:
        F1 as a fraction in [0, 1] (0 when there is neither a TP nor anything to find).
    """
    if not 0.0 < overlap <= 1.0:
        raise ValueError(f"overlap must be in (0, 1], got {overlap}")
    tp = fp = fn = 0
    for t, p in _episodes(truth, pred):
        a, b, c = _segment_counts(t, p, overlap)
        tp, fp, fn = tp + a, fp + b, fn + c
    return _f1(_ratio(tp, tp + fp), _ratio(tp, tp + fn))


def _cases(truth: Sequence, pred: Sequence, cases: Sequence):
    """Per case (the ticks of one case id within one episode): its truth and prediction."""
    eps = _episodes(truth, pred)
    if len(cases) != len(eps):
        raise ValueError(f"{len(eps)} episodes but case ids for {len(cases)}")
    for n, ((t, p), c) in enumerate(zip(eps, cases, strict=True)):
        c = np.asarray(c)
        if c.shape != t.shape:
            raise ValueError(f"episode {n}: case ids of shape {c.shape}, labels {t.shape}")
        for case in np.unique(c):
            mask = c == case
            yield t[mask], p[mask]


def case_f1(truth: Sequence, pred: Sequence, cases: Sequence, overlap: float = 0.5) -> dict:
    """F1@overlap as the paper reads it: an anomaly case is detected when the frame-wise IoU of
    its ground truth and the detection exceeds ``overlap``.

    The unit is one case: the ticks of one case id (our evaluation: one skill execution, which
    the monitor filters on its own) within one episode. A case whose ground truth marks an
    anomaly is a TP when ``|gt & pred| / |gt | pred| > overlap``, else an FN; a case without
    one is an FP if anything in it was predicted anomalous, else a TN. Unlike MS-TCN's
    segmental F1 (:func:`segmental_f1`), an alarm broken into several runs is not punished;
    an alarm far longer or shorter than the anomaly is.

    Returns:
        ``{"f1", "tp", "fp", "fn", "tn"}``: F1 as a fraction in [0, 1] and the case counts.
    """
    if not 0.0 <= overlap < 1.0:
        raise ValueError(f"overlap must be in [0, 1), got {overlap}")
    tp = fp = fn = tn = 0
    for t, p in _cases(truth, pred, cases):
        if t.any():
            iou = np.sum(t & p) / np.sum(t | p)
            tp, fn = (tp + 1, fn) if iou > overlap else (tp, fn + 1)
        elif p.any():
            fp += 1
        else:
            tn += 1
    f1 = _ratio(2 * tp, 2 * tp + fp + fn)
    return {"f1": f1, "tp": tp, "fp": fp, "fn": fn, "tn": tn}


def runs_per_anomaly(truth: Sequence, pred: Sequence, cases: Sequence) -> dict:
    """How broken the alarms are: predicted anomaly runs per anomalous case.

    Returns:
        ``mean`` runs per anomalous case that was flagged at all (1.0 is one unbroken alarm),
        ``max``, ``flagged`` and ``anomalous`` case counts.
    """
    counts = [len(segments(p)) for t, p in _cases(truth, pred, cases) if t.any()]
    flagged = [n for n in counts if n > 0]
    return {
        "mean": float(np.mean(flagged)) if flagged else math.nan,
        "max": max(flagged, default=0),
        "flagged": len(flagged),
        "anomalous": len(counts),
    }


def detection_delay(truth: Sequence, pred: Sequence, dt: float) -> dict:
    """Delay from the first ground-truth anomaly tick to the first predicted anomaly tick.

    A detection before the ground-truth onset counts (negative delay = early warning).

    Args:
        truth: Per-episode ground truth.
        pred: Per-episode predictions.
        dt: Monitor tick period (s).

    Returns:
        ``mean_s``: mean delay (s) over episodes with a GT anomaly and a detection (NaN if there
        is none); ``per_episode``: delay (s) per episode, ``None`` for a miss or an episode
        without GT anomaly; ``missed``: GT-anomalous episodes never detected; ``n_anomalous``:
        episodes with a GT anomaly.
    """
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    per: list[float | None] = []
    missed = n_anom = 0
    for t, p in _episodes(truth, pred):
        if not t.any():
            per.append(None)
            continue
        n_anom += 1
        if not p.any():
            missed += 1
            per.append(None)
            continue
        per.append(float(int(np.argmax(p)) - int(np.argmax(t))) * dt)
    found = [d for d in per if d is not None]
    return {
        "mean_s": float(np.mean(found)) if found else math.nan,
        "per_episode": per,
        "missed": missed,
        "n_anomalous": n_anom,
    }


def early_warnings(truth: Sequence, pred: Sequence) -> dict:
    """How many false-positive ticks are early warnings, and the frame F1 without them.

    An early warning is a predicted anomaly tick before the first ground-truth anomaly tick of
    an episode that has one (the same onset as :func:`detection_delay`'s, where such a tick
    makes the delay negative): the aim of an overshooting pour is wrong seconds before a drop
    falls, and the ground truth begins with the drop. Frame-wise scores count those ticks as
    false positives, so a monitor that warns early, which is what prevention needs, scores a
    lower precision than one that waits. Ticks after the onset, and any alarm in an episode
    without ground-truth anomaly, stay false positives.

    Returns:
        ``fp``: false-positive ticks; ``early``: those that are early warnings; ``share``:
        ``early / fp`` (NaN without false positives); ``f1_early_ok``: frame-wise F1 with the
        early warnings left out of the count (neither false nor true positives), in [0, 1].
    """
    tp = fp = fn = early = 0
    for t, p in _episodes(truth, pred):
        tp += int(np.sum(t & p))
        fp += int(np.sum(~t & p))
        fn += int(np.sum(t & ~p))
        if t.any():
            early += int(np.sum(p[: int(np.argmax(t))]))
    return {
        "fp": fp,
        "early": early,
        "share": early / fp if fp else math.nan,
        "f1_early_ok": _ratio(2 * tp, 2 * tp + (fp - early) + fn),
    }
