"""Causal majority filter over a sliding window (the paper uses eight monitor ticks).

A tick is confirmed anomalous when a strict majority of the last ``window`` raw decisions are
anomalous, i.e. more than ``window / 2`` of them (5 of 8 by default; a 4-4 tie is normal, since
a supervisor acts on the filtered decision and a false halt is costly). Before the window has
filled, the missing ticks count as normal: the filter then needs the same number of anomalous
ticks (5 by default) as later in the episode, so the latency of a confirmation does not depend on
when in the skill the anomaly begins, and a single anomalous first tick cannot raise an alarm.
"""

from __future__ import annotations

from collections import deque

import numpy as np


def _check_window(window: int) -> int:
    if int(window) != window or window < 1:
        raise ValueError(f"majority filter window must be an integer >= 1, got {window}")
    return int(window)


class MajorityFilter:
    """Streaming causal majority filter.

    Args:
        window: Number of ticks in the window (>= 1).
    """

    def __init__(self, window: int = 8) -> None:
        self.window = _check_window(window)
        self._buf: deque[bool] = deque(maxlen=self.window)
        self._count = 0
        self._need = self.window // 2 + 1

    def reset(self) -> None:
        """Forget all past decisions (a new skill execution)."""
        self._buf.clear()
        self._count = 0

    def __call__(self, raw: bool) -> bool:
        """Push this tick's raw decision; return the filtered one."""
        if len(self._buf) == self.window and self._buf[0]:
            self._count -= 1
        self._buf.append(bool(raw))
        self._count += bool(raw)
        return self._count >= self._need


def majority_filter(raw: np.ndarray, window: int = 8) -> np.ndarray:
    """Offline version of :class:`MajorityFilter` over one episode (identical output).

    Args:
        raw: Raw per-tick decisions, shape (T,), bool.
        window: Window length in ticks.

    Returns:
        Filtered decisions, shape (T,), bool.
    """
    window = _check_window(window)
    r = np.asarray(raw, dtype=bool).astype(np.int64)
    csum = np.concatenate([[0], np.cumsum(r)])
    idx = np.arange(1, len(r) + 1)
    counts = csum[idx] - csum[np.maximum(idx - window, 0)]
    return counts >= window // 2 + 1


def majority_filter_per_skill(raw: np.ndarray, skill: np.ndarray, window: int = 8) -> np.ndarray:
    """:func:`majority_filter` restarted at every change of ``skill`` (T,), as the
    :class:`detectors.Monitor` restarts its filter at every skill execution.

    This is how a logged per-tick raw decision (an expert's own, or a fusion rule recomputed
    offline) is filtered the way the monitor would have filtered it.
    """
    raw = np.asarray(raw, dtype=bool)
    skill = np.asarray(skill)
    out = np.zeros(len(raw), dtype=bool)
    starts = np.flatnonzero(np.diff(skill, prepend=np.nan) != 0)
    for a, b in zip(starts, [*starts[1:], len(raw)], strict=True):
        out[a:b] = majority_filter(raw[a:b], window)
    return out
