"""The force the GMR judges, read a second time: from the arm's joint-torque estimate.

A robot that estimates the external force on its tool from its joint torques (a Panda's
``O_F_ext_hat_K``; the simulated arm's ``arm_force``) measures what the wrist sensor measures
with a second, independent sensor. A force that changes on the tool (a push, a lighter
bottle, a box that does not move) changes both readings; a wrist whose bias drifts, or that
recovers from a bias, changes one. So where the arm's estimate is trusted (the monitor's bias
check is on: :meth:`detectors.Monitor.set_bias_check`), the GMR judges each of its force
modalities on both readings and calls it anomalous only where both are (two out of two):
the smaller of the two distances decides.

The wrist-derived feature groups (``skills/features.py``), as the arm's estimate gives them,
with ``0`` the execution's first judged tick and ``gap0 = arm_force_0 - force_0`` the two
readings' difference there (N, base frame)::

    force'        = arm_force
    force_change' = force_change_0 + (arm_force - arm_force_0)   (= arm_force - the arm's reference)
    held_weight'  = held_weight - gap0_z

``force_change`` is the force minus its reference at the skill's start; the arm's reference is
the wrist's plus the readings' gap, taken at the first tick (the same as at the start where the
execution begins the skill, and where a resumed one does while the gap held). A bias that was
already in the wrist when the skill began is then in the wrist's reference and its held weight,
and not in the arm's. Torque has no second reading here: a modality with another group is
judged on the wrist alone.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

# The feature groups this module reads a second time (skills/features.py names them).
SECOND_GROUPS = frozenset({"force", "force_change", "held_weight"})


class ArmForceReading:
    """One skill execution's second reading of the wrist-derived groups (module docstring)."""

    def __init__(self) -> None:
        self._first: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None

    def reset(self) -> None:
        """A new skill execution: its first tick sets the references."""
        self._first = None

    def groups(self, features: Mapping[str, object]) -> dict[str, np.ndarray] | None:
        """The groups of ``features`` in :data:`SECOND_GROUPS`, as the arm's estimate reads
        them; None where the tick carries no ``arm_force`` or no ``force``."""
        arm, force = features.get("arm_force"), features.get("force")
        if arm is None or force is None:
            return None
        arm = np.asarray(arm, float).reshape(3)
        change, weight = features.get("force_change"), features.get("held_weight")
        if self._first is None:
            self._first = (
                arm.copy(),
                np.asarray(force, float).reshape(3).copy(),
                None if change is None else np.asarray(change, float).reshape(3).copy(),
            )
        arm0, force0, change0 = self._first
        out = {"force": arm}
        if change is not None and change0 is not None:
            out["force_change"] = change0 + (arm - arm0)
        if weight is not None:
            out["held_weight"] = np.asarray(weight, float).reshape(1) - (arm0 - force0)[2]
        return out
