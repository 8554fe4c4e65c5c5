r"""The numbers that define a Cartesian DMP: its hyperparameters and its fitted parameters.

Forcing term, normalised Gaussians in the phase ``s`` times ``s``::

    f(s) = s * sum_i w_i psi_i(s) / sum_i psi_i(s),   psi_i = exp(-h_i (s - c_i)^2)

with centres ``c_i = exp(-alpha_s k_i)``, ``k_i`` evenly spaced in ``[0, 1]`` (evenly in time
over the nominal duration), widths ``h_i = 1 / (c_i - c_{i+1})^2`` (the last width repeats the
one before). ``f`` has six components ``[f_p (3, m), f_o (3, rad)]``, both scaled by ``tau^2``
(see :mod:`skills.dmp.integration`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skills.dmp.validation import check_positive

__all__ = ["DMPHyperparameters", "DMPParameters"]


@dataclass(frozen=True, eq=False)
class DMPHyperparameters:
    """What is chosen before fitting: basis, gains, phase stopping, tolerances, substep.

    Attributes:
        n_basis: Number of Gaussian basis functions (>= 2).
        alpha_z: Damping gain (1/s scaled by tau); 25 after Ijspeert 2013.
        beta_z: Stiffness ratio; ``alpha_z / 4`` (critical damping) when None.
        alpha_s: Canonical decay; the default gives ``s_end = s(tau) = 0.01``.
        alpha_err: Phase-stopping gain (1/m): an error of ``1/alpha_err`` halves the phase rate.
        rotation_weight: m per rad when combining orientation error into the tracking error.
        regularization: Ridge coefficient on the per-sample normal equations.
        goal_tolerance: Convergence bound for ``done`` (m, and m/s on the velocity).
        rotation_tolerance: Convergence bound for ``done`` (rad, and rad/s).
        max_substep: Largest internal integration step (s); longer steps are subdivided.
        centers: Basis centres ``c_i`` (n_basis,), derived.
        widths: Basis widths ``h_i`` (n_basis,), derived.
        s_end: Phase at the end of the demonstrated motion, ``exp(-alpha_s)``, derived.
    """

    n_basis: int = 30
    alpha_z: float = 25.0
    beta_z: float | None = None
    alpha_s: float = float(np.log(100.0))
    alpha_err: float = 100.0
    rotation_weight: float = 0.1
    regularization: float = 1e-8
    goal_tolerance: float = 1e-3
    rotation_tolerance: float = 1e-2
    max_substep: float = 1e-3
    centers: np.ndarray = field(init=False, repr=False)
    widths: np.ndarray = field(init=False, repr=False)
    s_end: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if int(self.n_basis) != self.n_basis or self.n_basis < 2:
            raise ValueError(f"n_basis must be an integer >= 2, got {self.n_basis}")
        alpha_z = check_positive(self.alpha_z, "alpha_z")
        beta_z = alpha_z / 4.0 if self.beta_z is None else check_positive(self.beta_z, "beta_z")
        values = {
            "n_basis": int(self.n_basis),
            "alpha_z": alpha_z,
            "beta_z": beta_z,
            "alpha_s": check_positive(self.alpha_s, "alpha_s"),
            "alpha_err": check_positive(self.alpha_err, "alpha_err", allow_zero=True),
            "rotation_weight": check_positive(
                self.rotation_weight, "rotation_weight", allow_zero=True
            ),
            "regularization": check_positive(
                self.regularization, "regularization", allow_zero=True
            ),
            "goal_tolerance": check_positive(self.goal_tolerance, "goal_tolerance"),
            "rotation_tolerance": check_positive(self.rotation_tolerance, "rotation_tolerance"),
            "max_substep": check_positive(self.max_substep, "max_substep"),
        }
        k = np.linspace(0.0, 1.0, values["n_basis"])
        values["centers"] = np.exp(-values["alpha_s"] * k)
        spacing = -np.diff(values["centers"])
        values["widths"] = 1.0 / np.append(spacing, spacing[-1]) ** 2
        values["s_end"] = float(np.exp(-values["alpha_s"]))
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def basis(self, s: np.ndarray) -> np.ndarray:
        """Regression features ``s psi_i(s) / sum_j psi_j(s)``, shape ``(..., n_basis)``."""
        s = np.asarray(s, dtype=float)[..., None]
        psi = np.exp(-self.widths * (s - self.centers) ** 2)
        return s * psi / np.maximum(np.sum(psi, axis=-1, keepdims=True), 1e-300)


@dataclass(frozen=True, eq=False)
class DMPParameters:
    """What fitting learns, in the DMP's frame ``F`` (the skill's object frame, or the base).

    Attributes:
        weights: Forcing-term weights (n_basis, 6) [position xyz, orientation xyz].
        start_position: Mean start of the demonstrations (3,), m.
        start_quaternion: Their mean start orientation (4,), xyzw.
        goal_position: Mean goal (3,), m.
        goal_quaternion: Mean goal orientation (4,), xyzw.
        tau: Mean demonstration duration, s (the nominal duration).
        n_demonstrations: How many demonstrations were fitted.
    """

    weights: np.ndarray
    start_position: np.ndarray
    start_quaternion: np.ndarray
    goal_position: np.ndarray
    goal_quaternion: np.ndarray
    tau: float
    n_demonstrations: int
