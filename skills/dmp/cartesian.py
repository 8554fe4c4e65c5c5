r"""The Cartesian DMP: fitted parameters, a run state, and the steps between them.

:class:`CartesianDMP` composes the parts of :mod:`skills.dmp`: its hyperparameters and fitted
parameters (:mod:`~skills.dmp.parameters`), learned by :mod:`~skills.dmp.fitting`, stored by
:mod:`~skills.dmp.file_format`; a reset builds the run state (:mod:`~skills.dmp.state`) that
:meth:`CartesianDMP.step` advances (:mod:`~skills.dmp.integration`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from skills.dmp.file_format import parameters_from_dict, parameters_to_dict
from skills.dmp.fitting import Demonstration, fit_parameters
from skills.dmp.integration import Substeps, integrate, tracking_scalar
from skills.dmp.parameters import DMPHyperparameters, DMPParameters
from skills.dmp.state import DMPState, Execution
from skills.dmp.validation import Pose, check_pose, check_positive
from skills.quaternion import pose_in_frame, quat_conjugate, quat_rotate

__all__ = ["CartesianDMP", "NotFittedError"]

Output = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]


class NotFittedError(RuntimeError, AttributeError):
    """A fitted attribute or a run of a DMP that was neither fitted nor loaded.

    An :class:`AttributeError` too, so ``hasattr(dmp, "weights_")`` tells a fitted DMP.
    """


def _hyperparameter_attribute(name: str) -> property:
    """A read-only attribute of the DMP: its hyperparameter ``name``."""
    return property(
        lambda self: getattr(self.hyperparameters, name),
        doc=f"``hyperparameters.{name}`` (see :class:`DMPHyperparameters`).",
    )


def _fitted_attribute(name: str) -> property:
    """A read-only fitted attribute of the DMP: its parameter ``name``."""
    return property(
        lambda self: getattr(self._fitted(), name),
        doc=f"``parameters_.{name}`` (see :class:`DMPParameters`).",
    )


class CartesianDMP:
    r"""Cartesian DMP with phase stopping, learned from demonstrations in an object frame.

    Canonical and transformation systems: :mod:`skills.dmp.integration`; forcing term and
    basis: :mod:`skills.dmp.parameters`; regression: :mod:`skills.dmp.fitting`.

    Amplitude scaling: none. ``f`` is learned in absolute units (m and rad, scaled by
    ``tau^2``) and is *not* multiplied by ``(g - y0)``: that factor is ill-conditioned when a
    component of ``g - y0`` is near zero and mirrors the motion when its sign flips. Spatial
    generalisation comes from the object frame instead. With this choice the system is linear
    in ``(y, g)``: moving the goal by ``d`` moves the trajectory by ``d (1 - (1 + w t) e^{-w t})``
    with ``w = sqrt(alpha_z beta_z) / tau``, so the endpoint moves by exactly ``d``.

    From the end of the demonstrated phase on (``s <= s_end``, i.e. progress 1) the forcing
    term is zero: the weights were fitted on ``s`` in ``[s_end, 1]`` only, and for a long skill
    whose demos still move near the end they are large (``f`` scales with ``tau^2``);
    extrapolating ``s f(s)`` there pushed the setpoint 0.3 m off the goal for seconds. With
    ``f = 0`` the system settles on ``g`` as a critically damped spring from where the
    demonstration ended (or from where a reset at progress 1 starts it).

    Progress (what expected VLM states are written against)::

        progress = min(1, ln(s) / ln(s_end)) = min(1, -ln(s) / alpha_s)

    i.e. the elapsed *nominal* time over ``tau``: it is 1 when ``tau`` seconds have elapsed without
    phase stopping and grows slower while the tracking error is large. :attr:`done` is
    ``progress == 1`` and the state converged to the goal (position error <= goal_tolerance,
    orientation error <= rotation_tolerance, ``|z|`` and ``|eta|`` below the same bounds).

    Args:
        hyperparameters: The hyperparameters; None: a :class:`DMPHyperparameters` made of
            ``overrides`` (its fields as keywords, e.g. ``CartesianDMP(n_basis=20)``).
        **overrides: Fields of :class:`DMPHyperparameters`, when ``hyperparameters`` is None.

    Attributes:
        hyperparameters: The :class:`DMPHyperparameters`; each field is also an attribute
            (``n_basis``, ``alpha_z``, ... ``max_substep``, ``centers``, ``widths``, ``s_end``).
        parameters_: The fitted :class:`DMPParameters` (None before :meth:`fit`), also as
            ``weights_`` (n_basis, 6) [position xyz, orientation xyz], ``start_position_``,
            ``start_quaternion_``, ``goal_position_``, ``goal_quaternion_`` (mean start and
            goal, frame ``F``), ``tau_`` (mean demonstration duration, s),
            ``n_demonstrations_``.
    """

    n_basis = _hyperparameter_attribute("n_basis")
    alpha_z = _hyperparameter_attribute("alpha_z")
    beta_z = _hyperparameter_attribute("beta_z")
    alpha_s = _hyperparameter_attribute("alpha_s")
    alpha_err = _hyperparameter_attribute("alpha_err")
    rotation_weight = _hyperparameter_attribute("rotation_weight")
    regularization = _hyperparameter_attribute("regularization")
    goal_tolerance = _hyperparameter_attribute("goal_tolerance")
    rotation_tolerance = _hyperparameter_attribute("rotation_tolerance")
    max_substep = _hyperparameter_attribute("max_substep")
    centers = _hyperparameter_attribute("centers")
    widths = _hyperparameter_attribute("widths")
    s_end = _hyperparameter_attribute("s_end")
    weights_ = _fitted_attribute("weights")
    start_position_ = _fitted_attribute("start_position")
    start_quaternion_ = _fitted_attribute("start_quaternion")
    goal_position_ = _fitted_attribute("goal_position")
    goal_quaternion_ = _fitted_attribute("goal_quaternion")
    tau_ = _fitted_attribute("tau")
    n_demonstrations_ = _fitted_attribute("n_demonstrations")

    def __init__(self, hyperparameters: DMPHyperparameters | None = None, **overrides: Any):
        if hyperparameters is None:
            hyperparameters = DMPHyperparameters(**overrides)
        elif overrides or not isinstance(hyperparameters, DMPHyperparameters):
            raise TypeError(
                "CartesianDMP takes a DMPHyperparameters or its fields as keywords, not both; "
                f"got {type(hyperparameters).__name__} and {sorted(overrides)}"
            )
        self.hyperparameters = hyperparameters
        self.parameters_: DMPParameters | None = None
        self._state: DMPState | None = None

    @classmethod
    def from_parameters(
        cls, hyperparameters: DMPHyperparameters, parameters: DMPParameters
    ) -> CartesianDMP:
        """A fitted DMP made of given hyperparameters and parameters."""
        dmp = cls(hyperparameters)
        dmp.parameters_ = parameters
        return dmp

    # ----------------------------------------------------------------------------- basis, fit
    def basis(self, s: np.ndarray) -> np.ndarray:
        """Regression features ``s psi_i(s) / sum_j psi_j(s)``, shape ``(..., n_basis)``."""
        return self.hyperparameters.basis(s)

    def forcing(self, s: np.ndarray) -> np.ndarray:
        """Forcing term ``[f_p, f_o]`` (..., 6) at phase ``s``."""
        weights = self._fitted().weights
        return self.basis(s) @ weights

    def fit(
        self,
        demonstrations: Demonstration | Sequence[Demonstration],
        object_poses: Sequence[Pose] | None = None,
    ) -> CartesianDMP:
        """Learn weights, mean start, goal and duration (:func:`fit_parameters`); returns self.

        Args:
            demonstrations: Demonstrations in the base frame when ``object_poses`` is given,
                otherwise already in the DMP frame ``F`` (see :meth:`Demonstration.in_frame`).
            object_poses: Base-frame object pose at each demonstration, one per demonstration.
        """
        self.parameters_ = fit_parameters(self.hyperparameters, demonstrations, object_poses)
        self._state = None
        return self

    def _fitted(self) -> DMPParameters:
        if self.parameters_ is None:
            raise NotFittedError("CartesianDMP is not fitted: call fit() or from_dict() first")
        return self.parameters_

    # ------------------------------------------------------------------------------- running
    def reset(
        self,
        start_pose: Pose | None = None,
        goal_pose: Pose | None = None,
        object_pose: Pose | None = None,
        tau: float | None = None,
        start_twist: np.ndarray | None = None,
        progress: float = 0.0,
    ) -> None:
        """Start a new execution at phase ``s = 1``, or at ``progress`` of the skill (resume).

        Args:
            start_pose: Base-frame start ``(p, q)``, normally the current TCP pose; the learned
                start (mapped through ``object_pose``) when None.
            goal_pose: Base-frame goal; when None the learned goal relative to the object,
                ``T_object * T_goal_``.
            object_pose: Base-frame pose of the frame ``F`` the DMP was learned in; the base
                frame itself (identity) when None.
            tau: Duration scale (s, > 0); the mean demonstration duration ``tau_`` when None.
            start_twist: Base-frame start twist (6,) ``[v (m/s), omega (rad/s)]``; zero if None.
            progress: Where in the skill to start, in [0, 1]: the phase ``s = exp(-alpha_s
                progress)`` and the clock ``progress * tau``. Resuming an interrupted skill
                from ``start_pose`` = the setpoint it was interrupted at: the forcing term
                goes on from that phase, the attractor pulls towards the same goal. At 1 (a
                skill interrupted after its phase had ended, while converging to its goal) the
                phase is at its end ``s_end`` and the clock at ``tau``: no forcing is left,
                the attractor alone pulls the state to the goal.
        """
        params = self._fitted()
        if not 0.0 <= progress <= 1.0:
            raise ValueError(f"progress must lie in [0, 1], got {progress}")
        if object_pose is None:
            p_f, q_f = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        else:
            p_f, q_f = check_pose(object_pose, "object_pose")
        tau = params.tau if tau is None else check_positive(tau, "tau")
        if start_pose is None:
            y, q = params.start_position.copy(), params.start_quaternion.copy()
        else:
            y, q = pose_in_frame(*check_pose(start_pose, "start_pose"), p_f, q_f)
        if goal_pose is None:
            g, q_g = params.goal_position.copy(), params.goal_quaternion.copy()
        else:
            g, q_g = pose_in_frame(*check_pose(goal_pose, "goal_pose"), p_f, q_f)
        z, eta = np.zeros(3), np.zeros(3)
        if start_twist is not None:
            twist = np.asarray(start_twist, dtype=float)
            if twist.shape != (6,) or not np.all(np.isfinite(twist)):
                raise ValueError(f"start_twist must be a finite (6,) array, got {twist.shape}")
            q_f_inv = quat_conjugate(q_f)
            z = tau * quat_rotate(q_f_inv, twist[:3])
            eta = tau * quat_rotate(q_f_inv, twist[3:])
        execution = Execution(frame=(p_f, q_f), goal=(g, q_g), tau=tau)
        s = float(np.exp(-self.alpha_s * progress))
        self._state = DMPState(execution, y=y, z=z, q=q, eta=eta, s=s, t=progress * tau)

    def step(self, dt: float, tracking_error: float | np.ndarray = 0.0) -> Output:
        """Advance by ``dt`` seconds and return the new desired state, base frame.

        Args:
            dt: Step (s, > 0); subdivided internally into steps of at most ``max_substep``.
            tracking_error: Scalar ``e`` (m) for phase stopping, or a (6,) array
                ``[position error (m), orientation error (rad)]`` combined as
                ``e = sqrt(|e_p|^2 + (rotation_weight |e_o|)^2)``. Held over ``dt``.

        Returns:
            position (3,) m, quaternion (4,) xyzw, linear velocity (3,) m/s, angular velocity
            (3,) rad/s, phase ``s``.
        """
        state = self._state
        if state is None:
            raise RuntimeError("call reset() before step()")
        hyper = self.hyperparameters
        dt = check_positive(dt, "dt")
        e = tracking_scalar(tracking_error, hyper.rotation_weight)
        steps = Substeps.of_step(dt, state.execution.tau, e, hyper)
        integrate(state, hyper, self._fitted().weights, steps)
        state.t = state.t + dt
        return state.output()

    def rollout(
        self, dt: float, duration: float | None = None, tracking_error: float = 0.0
    ) -> dict[str, np.ndarray]:
        """Step from the current state for ``duration`` s (default ``tau``); stacked outputs.

        Returns:
            ``{"t", "position", "quaternion", "linear_velocity", "angular_velocity", "s",
            "progress"}``, time-major arrays, base frame; ``t`` is time since :meth:`reset`.
        """
        if self._state is None:
            raise RuntimeError("call reset() before rollout()")
        tau = self._state.execution.tau
        duration = tau if duration is None else check_positive(duration, "duration")
        n = int(round(duration / check_positive(dt, "dt")))
        keys = ("position", "quaternion", "linear_velocity", "angular_velocity", "s")
        out: dict[str, list] = {k: [] for k in (*keys, "t", "progress")}
        for _ in range(n):
            for k, v in zip(keys, self.step(dt, tracking_error), strict=True):
                out[k].append(v)
            out["t"].append(self._state.t)
            out["progress"].append(self.progress)
        return {k: np.asarray(v) for k, v in out.items()}

    @property
    def s(self) -> float:
        """Current phase (1 at reset)."""
        return 1.0 if self._state is None else float(self._state.s)

    @property
    def tau(self) -> float:
        """Duration scale of the current execution (s)."""
        if self._state is None:
            return self._fitted().tau
        return float(self._state.execution.tau)

    @property
    def time(self) -> float:
        """Seconds integrated since :meth:`reset`."""
        return 0.0 if self._state is None else float(self._state.t)

    @property
    def progress(self) -> float:
        """``min(1, ln(s) / ln(s_end))`` in [0, 1], monotone in time; 1 after ``tau`` nominal s,
        and exactly 1 from the phase's end ``s_end`` on (where the forcing term is zero)."""
        s = self.s
        if s <= self.s_end:
            return 1.0
        return float(min(1.0, -math.log(max(s, 1e-300)) / self.alpha_s))

    @property
    def done(self) -> bool:
        """Progress is 1, the pose is within the goal tolerances (m, rad) and the velocities
        within the same numbers per second (m/s, rad/s).

        Velocities are ``z / tau`` and ``eta / tau``: bounding the scaled ``z`` itself would
        ask a slow skill (large ``tau``) to be far stiller than a quick one.
        """
        if self._state is None or self.progress < 1.0:
            return False
        hyper = self.hyperparameters
        return self._state.converged(hyper.goal_tolerance, hyper.rotation_tolerance)

    def goal_pose(self) -> Pose:
        """Goal of the current execution, base frame."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state.goal_pose()

    # --------------------------------------------------------------------------- persistence
    def to_dict(self, json_compatible: bool = False) -> dict[str, Any]:
        """Plain data (arrays, floats, ints, str) with ``format_version``; lists if JSON wanted.

        ``np.savez(path, **dmp.to_dict())`` and ``json.dump(dmp.to_dict(True), f)`` both work;
        :meth:`from_dict` reads either back (:mod:`skills.dmp.file_format`).
        """
        return parameters_to_dict(self.hyperparameters, self._fitted(), json_compatible)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CartesianDMP:
        """Rebuild a fitted DMP from :meth:`to_dict` output (also a loaded ``npz``)."""
        return cls.from_parameters(*parameters_from_dict(data))
