"""What the GMR was taught, kept beside its model: ``taught.npz`` in a model directory.

Two things the fitted mixture alone does not keep:

* the nominal executions it was fitted on, per skill (feature groups, SI units, one array per
  group and execution), so that adaptation (:meth:`detectors.Monitor.adapt`,
  ``moe-demo adapt``) can fit it again with a user's executions *added*, not replacing them;
* the start contexts of the task's anomalies (:class:`~detectors.competence.TaughtContexts`),
  so that the expert can tell an anomaly present from the start (an empty bottle) from an
  object it was never shown.

Layout: ``exec/SKILL/INDEX/GROUP`` arrays ``(T, d)``, ``context/SKILL/ANOMALY/GROUP`` arrays
``(n, d)``, and a JSON header ``meta`` (format, version, provenance). Float32 where the values
allow it would halve the file, but a refit must reproduce the shipped model bit for bit, so
the executions stay float64.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from detectors.competence import TaughtContexts
from detectors.gmr_expert import GMRExpert
from detectors.io import check_format, corrupted_file_error, missing_file_error

TAUGHT_FILE = "taught.npz"
TAUGHT_FORMAT = "moe-demo/taught"
TAUGHT_VERSION = 1

Execution = Mapping[str, np.ndarray]  # feature group -> (T, d), one skill execution


@dataclass
class TaughtData:
    """The GMR's training executions and the taught anomalies' start contexts.

    Attributes:
        executions: Per skill id, its nominal executions in training order.
        contexts: The taught anomalies' start contexts.
        provenance: Where they came from (training seed, adaptation runs, ...).
    """

    executions: dict[str, list[Execution]] = field(default_factory=dict)
    contexts: TaughtContexts = field(default_factory=TaughtContexts)
    provenance: dict = field(default_factory=dict)

    def with_executions(
        self, added: Mapping[str, Sequence[Execution]], provenance: Mapping
    ) -> TaughtData:
        """These data with ``added`` executions appended per skill, and what added them
        appended to ``provenance["adaptations"]``."""
        executions = {s: list(e) for s, e in self.executions.items()}
        for skill, runs in added.items():
            executions.setdefault(skill, []).extend(runs)
        prov = dict(self.provenance)
        prov["adaptations"] = [*prov.get("adaptations", []), dict(provenance)]
        return TaughtData(executions, self.contexts, prov)


def save_taught(data: TaughtData, path: str | Path) -> None:
    """Write ``data`` to ``path`` (``.npz``)."""
    arrays: dict[str, np.ndarray] = {}
    for skill, runs in data.executions.items():
        for i, run in enumerate(runs):
            for group, values in run.items():
                arrays[f"exec/{skill}/{i}/{group}"] = np.asarray(values, float)
    arrays |= data.contexts.to_arrays()
    meta = {
        "format": TAUGHT_FORMAT,
        "format_version": TAUGHT_VERSION,
        "provenance": data.provenance,
    }
    arrays["meta"] = np.array(json.dumps(meta, default=str))
    np.savez_compressed(path, **arrays)


def load_taught(
    path: str | Path, rebuild_hint: str = "moe-demo train TASK", executions: bool = True
) -> TaughtData:
    """Read a file written by :func:`save_taught` (``executions=False``: the contexts only,
    what a monitor needs; the executions are what adaptation needs).

    Raises:
        ModelFileError: The file is missing or unreadable; FormatVersionError: another format.
    """
    path, what = Path(path), "taught data"
    if not path.exists():
        raise missing_file_error(path, what, rebuild_hint)
    try:
        with np.load(path, allow_pickle=False) as npz:
            keys = [k for k in npz.files if executions or not k.startswith("exec/")]
            arrays = {k: npz[k] for k in keys}
        meta = json.loads(str(arrays.pop("meta")))
    except (OSError, ValueError, KeyError) as exc:
        raise corrupted_file_error(path, what, rebuild_hint, f"unreadable ({exc})") from exc
    check_format(meta, TAUGHT_FORMAT, TAUGHT_VERSION, path, what, rebuild_hint)
    executions: dict[str, dict[int, dict[str, np.ndarray]]] = {}
    for key, value in arrays.items():
        parts = key.split("/")
        if len(parts) == 4 and parts[0] == "exec":
            _, skill, index, group = parts
            executions.setdefault(skill, {}).setdefault(int(index), {})[group] = value
    return TaughtData(
        {s: [runs[i] for i in sorted(runs)] for s, runs in executions.items()},
        TaughtContexts.from_arrays(arrays),
        meta.get("provenance", {}),
    )


def refit_with_taught(
    gmr: GMRExpert,
    taught: TaughtData,
    added: Mapping[str, Sequence[Execution]],
    seed: int,
) -> GMRExpert:
    """``gmr`` fitted again on its taught executions with ``added`` ones (per skill), its
    spec, alpha, contexts and units kept: the thresholds are again the largest training
    distances, now over the added executions too.

    Raises:
        ValueError: The taught data lacks a skill's executions (a refit on the added ones
            alone would forget what the expert was taught).
    """
    missing = sorted(s for s in gmr.models if not taught.executions.get(s))
    if missing:
        raise ValueError(
            f"the taught data has no executions of skills {missing}: adapting would forget "
            "what the GMR was taught; rebuild it with `moe-demo train TASK --taught-only`"
        )
    executions = {skill: [*taught.executions[skill], *added.get(skill, [])] for skill in gmr.models}
    return gmr.refit(executions, seed=seed)


def load_contexts(directory: str | Path, rebuild_hint: str) -> TaughtContexts | None:
    """A model directory's taught contexts (its ``taught.npz`` without the executions), or
    None when it has none: the GMR expert then judges no context."""
    path = Path(directory) / TAUGHT_FILE
    return load_taught(path, rebuild_hint, executions=False).contexts if path.exists() else None
