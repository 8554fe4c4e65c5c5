"""A fitted DMP as plain data, and back: the format of ``models/TASK/dmps.json``'s skills.

One flat mapping, in this key order (a re-save of a loaded file writes the same bytes)::

    format_version  int, FORMAT_VERSION
    kind            "CartesianDMP"
    n_basis         int
    alpha_z ... max_substep   float, the hyperparameters (HYPERPARAMETER_KEYS)
    weights_        (n_basis, 6)
    start_position_, start_quaternion_, goal_position_, goal_quaternion_   (3,), (4,), frame F
    tau_            float, s
    n_demonstrations_   int

Arrays are numpy arrays (``np.savez``) or nested lists (``json``);
:func:`parameters_from_dict` reads either, and a loaded ``npz`` (0-d arrays for the scalars).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from skills.dmp.parameters import DMPHyperparameters, DMPParameters
from skills.dmp.validation import check_positive
from skills.quaternion import check_quaternion, quat_normalize

__all__ = ["FORMAT_VERSION", "HYPERPARAMETER_KEYS", "parameters_from_dict", "parameters_to_dict"]

FORMAT_VERSION = 1
KIND = "CartesianDMP"

HYPERPARAMETER_KEYS = (
    "alpha_z",
    "beta_z",
    "alpha_s",
    "alpha_err",
    "rotation_weight",
    "regularization",
    "goal_tolerance",
    "rotation_tolerance",
    "max_substep",
)
# key -> (DMPParameters field, shape; None: (n_basis, 6))
_ARRAYS: dict[str, tuple[str, tuple[int, ...] | None]] = {
    "weights_": ("weights", None),
    "start_position_": ("start_position", (3,)),
    "start_quaternion_": ("start_quaternion", (4,)),
    "goal_position_": ("goal_position", (3,)),
    "goal_quaternion_": ("goal_quaternion", (4,)),
}


def parameters_to_dict(
    hyper: DMPHyperparameters, params: DMPParameters, json_compatible: bool = False
) -> dict[str, Any]:
    """Plain data (arrays, floats, ints, str) with ``format_version``; lists if JSON wanted.

    ``np.savez(path, **data)`` and ``json.dump(data, f)`` (with ``json_compatible``) both
    work; :func:`parameters_from_dict` reads either back.
    """
    d: dict[str, Any] = {"format_version": FORMAT_VERSION, "kind": KIND, "n_basis": hyper.n_basis}
    d.update({k: float(getattr(hyper, k)) for k in HYPERPARAMETER_KEYS})
    for key, (name, _) in _ARRAYS.items():
        arr = np.array(getattr(params, name), dtype=float)
        d[key] = arr.tolist() if json_compatible else arr
    d["tau_"] = float(params.tau)
    d["n_demonstrations_"] = int(params.n_demonstrations)
    return d


def parameters_from_dict(data: Mapping[str, Any]) -> tuple[DMPHyperparameters, DMPParameters]:
    """The hyperparameters and fitted parameters in :func:`parameters_to_dict` output (also a
    loaded ``npz``), checked: version, kind, shapes, finite values, unit quaternions (normalised).
    """

    def scalar(key: str) -> Any:
        if key not in data:
            raise ValueError(f"CartesianDMP data is missing key {key!r}")
        return np.asarray(data[key]).item()

    version = scalar("format_version")
    if version != FORMAT_VERSION:
        raise ValueError(
            f"unsupported CartesianDMP format_version {version}, expected {FORMAT_VERSION}"
        )
    if scalar("kind") != KIND:
        raise ValueError(f"data is of kind {scalar('kind')!r}, expected {KIND!r}")
    hyper = DMPHyperparameters(
        n_basis=int(scalar("n_basis")), **{k: float(scalar(k)) for k in HYPERPARAMETER_KEYS}
    )
    arrays = {}
    for key, (name, shape) in _ARRAYS.items():
        if key not in data:
            raise ValueError(f"CartesianDMP data is missing key {key!r}")
        arr = np.asarray(data[key], dtype=float)
        shape = (hyper.n_basis, 6) if shape is None else shape
        if arr.shape != shape or not np.all(np.isfinite(arr)):
            raise ValueError(f"{key} must be a finite array of shape {shape}, got {arr.shape}")
        arrays[name] = arr
    for key in ("start_quaternion_", "goal_quaternion_"):
        name = _ARRAYS[key][0]
        arrays[name] = quat_normalize(check_quaternion(arrays[name], key))
    params = DMPParameters(
        **arrays,
        tau=check_positive(scalar("tau_"), "tau_"),
        n_demonstrations=int(scalar("n_demonstrations_")),
    )
    return hyper, params
