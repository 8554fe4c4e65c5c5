"""Model files: a format version, the data needed to rebuild the model, and its provenance.

A GMR expert is one ``.npz`` (``save_gmr_expert`` / ``load_gmr_expert``): per skill the GMM
parameters, the thresholds, the spec and group dimensions (as JSON), plus alpha and a provenance
dict (scenario, seed, ...). VLM weights are written by :meth:`detectors.vlm_model.VLMModel.save`.
Reading a file of another format version raises :class:`FormatVersionError` naming the command
that rebuilds it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # avoid an import cycle: gmr_expert does not need io at import time
    from detectors.gmr_expert import GMRExpert

GMR_FORMAT = "moe-demo/gmr"
GMR_FORMAT_VERSION = 1


class FormatVersionError(ValueError):
    """A model file of another format (version) than this code reads."""


def check_format(
    meta: object, fmt: str, version: int, path: str | Path, what: str, rebuild_hint: str
) -> None:
    """Raise :class:`FormatVersionError` unless ``meta`` names format ``fmt`` at ``version``.

    Args:
        meta: The file's header, a mapping with ``format`` and ``format_version``.
        what: What the file holds, for the message (e.g. "GMR model").
        rebuild_hint: The command that rebuilds the file, named in the message.
    """
    got = meta if isinstance(meta, Mapping) else {}
    if got.get("format") != fmt or got.get("format_version") != version:
        raise FormatVersionError(
            f"{path}: {what} of format {got.get('format')!r} version "
            f"{got.get('format_version')!r}, this code reads {fmt!r} version {version}; "
            f"rebuild it with `{rebuild_hint}`"
        )


def save_gmr_expert(expert: GMRExpert, path: str | Path, provenance: Mapping | None = None) -> None:
    """Write every skill model of ``expert`` to one ``.npz`` file."""
    meta = {
        "format": GMR_FORMAT,
        "format_version": GMR_FORMAT_VERSION,
        "alpha": expert.alpha,
        "name": expert.name,
        "skills": {},
        "provenance": dict(provenance or {}),
    }
    arrays: dict[str, np.ndarray] = {}
    for i, (skill, m) in enumerate(expert.models.items()):
        meta["skills"][skill] = {
            "index": i,
            "spec": m.spec.to_dict(),
            "group_dims": dict(m.group_dims),
            "empty_components": list(m.empty_components_),
        }
        arrays[f"s{i}_priors"] = m.priors_
        arrays[f"s{i}_means"] = m.means_
        arrays[f"s{i}_covariances"] = m.covariances_
        arrays[f"s{i}_d_max"] = m.d_max_
    # json.dumps(default=str) so a provenance with e.g. Paths still saves.
    arrays["meta"] = np.array(json.dumps(meta, default=str))
    with open(Path(path), "wb") as fh:  # np.savez would append ".npz" to a bare name
        np.savez(fh, **arrays)


def load_gmr_expert(path: str | Path, rebuild_hint: str = "moe-demo train TASK") -> GMRExpert:
    """Read a file written by :func:`save_gmr_expert`.

    Args:
        path: The ``.npz`` file.
        rebuild_hint: The command that rebuilds the file, named in version errors.

    Raises:
        FormatVersionError: Not a GMR file of this format version.
    """
    from detectors.gmr import GMRModel, GMRSpec
    from detectors.gmr_expert import GMRExpert

    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
        meta = json.loads(str(data["meta"]))
    except (OSError, KeyError, ValueError) as exc:
        raise FormatVersionError(
            f"{path}: not a readable {GMR_FORMAT} file ({exc}); rebuild it with `{rebuild_hint}`"
        ) from exc
    check_format(meta, GMR_FORMAT, GMR_FORMAT_VERSION, path, "GMR model", rebuild_hint)
    models = {}
    for skill, s in meta["skills"].items():
        i = s["index"]
        models[skill] = GMRModel.from_gmm(
            GMRSpec.from_dict(s["spec"]),
            s["group_dims"],
            data[f"s{i}_priors"],
            data[f"s{i}_means"],
            data[f"s{i}_covariances"],
            d_max=data[f"s{i}_d_max"],
            empty_components=s["empty_components"],
        )
    expert = GMRExpert(models, alpha=meta["alpha"], name=meta["name"])
    expert.provenance = meta["provenance"]
    return expert
