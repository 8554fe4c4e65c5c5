"""One-off: rewrite version-1 model files (no checksum) in format version 2, values unchanged.

Format version 2 of ``gmr.npz`` and ``vlm.pt`` adds a SHA-256 checksum to the header
(``detectors/io.py``, issue 19). This reads each version-1 file with the version-1 reader logic
(kept here, not in ``detectors``), writes it with the current writer, reads the result back with
the current reader and checks that every array and tensor is bit-identical (``np.array_equal``
and ``torch.equal``, same dtype and shape) and every header entry (provenance included) equal.
A file is replaced only if all of that holds; a file already at version 2 is left alone.

Usage::

    python -m demo.migrate_models models/pouring models/box_grasping

Retraining (``moe-demo train TASK``) also gives version-2 files, but other numbers.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from detectors import GMRExpert, VLMModel, load_gmr_expert, save_gmr_expert
from detectors.io import gmr_expert_from_arrays

GMR_ARRAYS = ("priors", "means", "covariances", "d_max")


# ------------------------------------------------------------------------------ version 1
def read_gmr_v1(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """Header and arrays of a version-1 ``gmr.npz``, as the version-1 reader took them."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    meta = json.loads(str(arrays.pop("meta")))
    if meta.get("format") != "moe-demo/gmr" or meta.get("format_version") != 1:
        raise ValueError(f"{path}: not a version-1 GMR file: {meta.get('format_version')!r}")
    return meta, arrays


def gmr_expert_v1(meta: dict, arrays: dict[str, np.ndarray]) -> GMRExpert:
    """The expert the version-1 reader built from that header and those arrays (version 2
    only added the checksum: the layout is the same)."""
    return gmr_expert_from_arrays(meta, arrays)


def read_vlm_v1(path: Path) -> dict:
    blob = torch.load(path, map_location="cpu", weights_only=True)
    if blob.get("format") != "moe-demo/vlm" or blob.get("format_version") != 1:
        raise ValueError(f"{path}: not a version-1 VLM file: {blob.get('format_version')!r}")
    return blob


def vlm_model_v1(blob: dict) -> VLMModel:
    """The model the version-1 reader built from that file's contents (the same layout)."""
    return VLMModel.from_blob(blob)


# ---------------------------------------------------------------------------- bit identity
def same_array(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)


def check_gmr(meta: dict, arrays: dict[str, np.ndarray], new: GMRExpert) -> list[str]:
    """What differs between the version-1 file and the expert read back from version 2."""
    problems = []
    if (new.alpha, new.name, new.provenance) != (meta["alpha"], meta["name"], meta["provenance"]):
        problems.append("alpha, name or provenance differ")
    if list(new.models) != list(meta["skills"]):
        problems.append(f"skills {list(new.models)} != {list(meta['skills'])}")
    for skill, s in meta["skills"].items():
        m, i = new.models[skill], s["index"]
        got = {"priors": m.priors_, "means": m.means_, "covariances": m.covariances_}
        got["d_max"] = m.d_max_
        for name in GMR_ARRAYS:
            if not same_array(arrays[f"s{i}_{name}"], got[name]):
                problems.append(f"{skill}/{name} differs")
        if m.spec.to_dict() != s["spec"] or dict(m.group_dims) != s["group_dims"]:
            problems.append(f"{skill}: spec or group_dims differ")
        if list(m.empty_components_) != s["empty_components"]:
            problems.append(f"{skill}: empty_components differ")
    return problems


def check_vlm(blob: dict, new: VLMModel) -> list[str]:
    problems = []
    old_sd, new_sd = blob["state_dict"], new.net.state_dict()
    if list(old_sd) != list(new_sd):
        problems.append("state-dict keys differ")
    for name, t in old_sd.items():
        u = new_sd[name]
        if t.dtype != u.dtype or t.shape != u.shape or not torch.equal(t, u):
            problems.append(f"tensor {name} differs")
    header = {
        "arch": new.arch,
        "vocab": new.tokenizer.vocab,
        "max_len": new.tokenizer.max_len,
        "img_size": new.img_size,
        "mean": new.mean.tolist(),
        "std": new.std.tolist(),
        "class_names": list(new.class_names),
        "provenance": new.provenance,
    }
    for key, value in header.items():
        if value != blob[key]:
            problems.append(f"{key} differs")
    return problems


# ------------------------------------------------------------------------------- migrate
def migrate_gmr(path: Path) -> str:
    meta, arrays = read_gmr_v1(path)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "gmr.npz"
        save_gmr_expert(gmr_expert_v1(meta, arrays), out, provenance=meta["provenance"])
        problems = check_gmr(meta, arrays, load_gmr_expert(out))
        if problems:
            raise SystemExit(f"{path}: not replaced, the rewrite differs: {problems}")
        path.write_bytes(out.read_bytes())
    n = sum(a.size for a in arrays.values())
    return f"{path}: version 1 -> 2, {len(arrays)} arrays ({n} values) bit-identical"


def migrate_vlm(path: Path) -> str:
    blob = read_vlm_v1(path)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "vlm.pt"
        vlm_model_v1(blob).save(out)
        problems = check_vlm(blob, VLMModel.load(out))
        if problems:
            raise SystemExit(f"{path}: not replaced, the rewrite differs: {problems}")
        path.write_bytes(out.read_bytes())
    sd = blob["state_dict"]
    n = sum(t.numel() for t in sd.values())
    return f"{path}: version 1 -> 2, {len(sd)} tensors ({n} values) bit-identical"


def main(directories: list[str]) -> None:
    for d in map(Path, directories):
        for name, migrate in (("gmr.npz", migrate_gmr), ("vlm.pt", migrate_vlm)):
            path = d / name
            try:
                print(migrate(path))
            except ValueError as err:  # already version 2, or not a model file
                print(f"{path}: left alone ({err})")


if __name__ == "__main__":
    main(sys.argv[1:])
