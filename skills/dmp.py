"""Cartesian dynamical movement primitives (position + unit-quaternion orientation).

Notation (SI units; quaternions ``(x, y, z, w)``, see :mod:`skills.quaternion`):
    ``y`` (m) position, ``q`` orientation, ``z = tau dy/dt`` (m), ``eta = tau omega`` (rad)
    scaled linear and angular velocity, ``g``/``q_g`` goal, ``s`` phase, ``tau`` (s) the nominal
    duration. The DMP lives in a frame ``F`` (the skill's object frame, or the base frame); its
    state is integrated in ``F`` and :meth:`CartesianDMP.step` returns it in the base frame.

References:
    A. J. Ijspeert, J. Nakanishi, H. Hoffmann, P. Pastor, S. Schaal, "Dynamical movement
    primitives: learning attractor models for motor behaviors", Neural Computation 25, 2013.
    A. Ude, B. Nemec, T. Petric, J. Morimoto, "Orientation in Cartesian space dynamic movement
    primitives", ICRA 2014.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from skills.quaternion import (
    check_quaternion,
    pose_compose,
    pose_in_frame,
    quat_conjugate,
    quat_error,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
)

__all__ = ["FORMAT_VERSION", "CartesianDMP", "Demonstration"]

FORMAT_VERSION = 1

Pose = tuple[np.ndarray, np.ndarray]


def _check_position(p: Any, name: str) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) in m, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} contains NaN or inf")
    return p


def _check_pose(pose: Any, name: str) -> Pose:
    if not isinstance(pose, (tuple, list)) or len(pose) != 2:
        raise ValueError(f"{name} must be a (position (3,), quaternion (4,)) pair")
    p = _check_position(pose[0], f"{name} position")
    q = np.asarray(pose[1], dtype=float)
    if q.shape != (4,):
        raise ValueError(f"{name} quaternion must have shape (4,) xyzw, got {q.shape}")
    q = check_quaternion(q, f"{name} quaternion")
    return p, quat_normalize(q)


def _check_positive(x: Any, name: str, allow_zero: bool = False) -> float:
    try:
        x = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {x!r}") from None
    if not np.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {x}")
    return x


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstrated motion: ``times`` (T,) s, ``positions`` (T, 3) m, ``quaternions`` (T, 4).

    Times must be strictly increasing (any origin). Quaternions must be unit; they are made
    sign-continuous (``q`` and ``-q`` are the same rotation) so finite differences are valid.
    """

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        p = np.asarray(self.positions, dtype=float)
        q = np.asarray(self.quaternions, dtype=float)
        if t.ndim != 1 or t.shape[0] < 5:
            raise ValueError(f"demonstration times must have shape (T,) with T >= 5, got {t.shape}")
        n = t.shape[0]
        if p.shape != (n, 3):
            raise ValueError(f"demonstration positions must have shape ({n}, 3), got {p.shape}")
        if q.shape != (n, 4):
            raise ValueError(f"demonstration quaternions must have shape ({n}, 4), got {q.shape}")
        for arr, name in ((t, "times"), (p, "positions")):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"demonstration {name} contain NaN or inf")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("demonstration times must be strictly increasing")
        q = quat_normalize(check_quaternion(q, "demonstration quaternions"))
        # Sign continuity: flip any sample pointing away from its predecessor.
        flips = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0.0, -1.0, 1.0))
        q[1:] *= flips[:, None]
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "quaternions", q)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.times[-1] - self.times[0])

    def in_frame(self, object_pose: Pose) -> Demonstration:
        """The same motion expressed in an object frame given by its base-frame pose."""
        p_o, q_o = _check_pose(object_pose, "object_pose")
        p_rel, q_rel = pose_in_frame(self.positions, self.quaternions, p_o, q_o)
        return Demonstration(self.times, p_rel, q_rel)


class CartesianDMP:
    r"""Cartesian DMP with phase stopping, learned from demonstrations in an object frame.

    Canonical system (phase ``s`` from 1 towards 0, Ijspeert et al. 2013 phase stopping)::

        tau ds/dt = -alpha_s s / (1 + alpha_err e)

    with ``e`` the tracking error passed to :meth:`step` (m; an orientation error counts
    ``rotation_weight`` m per rad). Without stopping ``s(t) = exp(-alpha_s t / tau)`` and
    ``s_end = s(tau) = exp(-alpha_s)``. Only the phase slows: the transformation system keeps
    its time constant, so while the robot is held the setpoint settles near the attractor of
    the frozen phase instead of running away from the robot.

    Position (Ijspeert et al. 2013), in frame ``F``::

        tau dz/dt = alpha_z (beta_z (g - y) - z) + f_p(s),    tau dy/dt = z

    Orientation (Ude et al. 2014), in frame ``F``, ``log(q) = (theta/2) n``::

        tau deta/dt = alpha_z (beta_z 2 log(q_g * conj(q)) - eta) + f_o(s)
        q(t + h) = exp(h / (2 tau) eta) * q(t)      (angular velocity omega = eta / tau)

    Forcing term, normalised Gaussians in ``s`` times ``s``::

        f(s) = s * sum_i w_i psi_i(s) / sum_i psi_i(s),   psi_i = exp(-h_i (s - c_i)^2)

    with centres ``c_i = exp(-alpha_s k_i)``, ``k_i`` evenly spaced in ``[0, 1]`` (evenly in
    time over the nominal duration), widths ``h_i = 1 / (c_i - c_{i+1})^2``.

    Amplitude scaling: none. ``f`` is learned in absolute units (m and rad, scaled by
    ``tau^2``) and is *not* multiplied by ``(g - y0)``: that factor is ill-conditioned when a
    component of ``g - y0`` is near zero and mirrors the motion when its sign flips. Spatial
    generalisation comes from the object frame instead. With this choice the system is linear
    in ``(y, g)``: moving the goal by ``d`` moves the trajectory by ``d (1 - (1 + w t) e^{-w t})``
    with ``w = sqrt(alpha_z beta_z) / tau``, so the endpoint moves by exactly ``d``.

    Weights solve ridge regression over all demonstration samples, stacked::

        w = argmin sum_k |Phi_k w - f_target,k|^2 / N + regularization |w|^2
        f_target,p = tau^2 ddy - alpha_z (beta_z (g - y) - tau dy)
        f_target,o = tau^2 domega - alpha_z (beta_z 2 log(q_g * conj(q)) - tau omega)

    each demonstration with its own ``tau`` (its duration) and goal (its last sample).

    Beyond the demonstrated phase (``s < s_end``, i.e. progress 1) the forcing term is zero:
    the weights were fitted on ``s`` in ``[s_end, 1]`` only, and for a long skill whose demos
    still move near the end they are large (``f`` scales with ``tau^2``); extrapolating
    ``s f(s)`` there pushed the setpoint 0.3 m off the goal for seconds. With ``f = 0`` the
    system settles on ``g`` as a critically damped spring from where the demonstration ended.

    Progress (what expected VLM states are written against)::

        progress = min(1, ln(s) / ln(s_end)) = min(1, -ln(s) / alpha_s)

    i.e. the elapsed *nominal* time over ``tau``: it is 1 when ``tau`` seconds have elapsed without
    phase stopping and grows slower while the tracking error is large. :attr:`done` is
    ``progress == 1`` and the state converged to the goal (position error <= goal_tolerance,
    orientation error <= rotation_tolerance, ``|z|`` and ``|eta|`` below the same bounds).

    Fitted attributes: ``weights_`` (n_basis, 6) [position xyz, orientation xyz],
    ``start_position_``, ``start_quaternion_``, ``goal_position_``, ``goal_quaternion_`` (mean
    start and goal, frame ``F``), ``tau_`` (mean demonstration duration, s),
    ``n_demonstrations_``.
    """

    def __init__(
        self,
        n_basis: int = 30,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_s: float = float(np.log(100.0)),
        alpha_err: float = 100.0,
        rotation_weight: float = 0.1,
        regularization: float = 1e-8,
        goal_tolerance: float = 1e-3,
        rotation_tolerance: float = 1e-2,
        max_substep: float = 1e-3,
    ) -> None:
        """Set hyperparameters.

        Args:
            n_basis: Number of Gaussian basis functions (>= 2).
            alpha_z: Damping gain (1/s scaled by tau); 25 after Ijspeert 2013.
            beta_z: Stiffness ratio; ``alpha_z / 4`` (critical damping) when None.
            alpha_s: Canonical decay; default gives ``s_end = s(tau) = 0.01``.
            alpha_err: Phase-stopping gain (1/m): an error of ``1/alpha_err`` halves the phase rate.
            rotation_weight: m per rad when combining orientation error into ``e``.
            regularization: Ridge coefficient on the per-sample normal equations.
            goal_tolerance: Convergence bound for :attr:`done` (m).
            rotation_tolerance: Convergence bound for :attr:`done` (rad).
            max_substep: Largest internal integration step (s); longer ``dt`` are subdivided.
        """
        if int(n_basis) != n_basis or n_basis < 2:
            raise ValueError(f"n_basis must be an integer >= 2, got {n_basis}")
        self.n_basis = int(n_basis)
        self.alpha_z = _check_positive(alpha_z, "alpha_z")
        self.beta_z = self.alpha_z / 4.0 if beta_z is None else _check_positive(beta_z, "beta_z")
        self.alpha_s = _check_positive(alpha_s, "alpha_s")
        self.alpha_err = _check_positive(alpha_err, "alpha_err", allow_zero=True)
        self.rotation_weight = _check_positive(rotation_weight, "rotation_weight", allow_zero=True)
        self.regularization = _check_positive(regularization, "regularization", allow_zero=True)
        self.goal_tolerance = _check_positive(goal_tolerance, "goal_tolerance")
        self.rotation_tolerance = _check_positive(rotation_tolerance, "rotation_tolerance")
        self.max_substep = _check_positive(max_substep, "max_substep")
        k = np.linspace(0.0, 1.0, self.n_basis)
        self.centers = np.exp(-self.alpha_s * k)
        spacing = -np.diff(self.centers)
        self.widths = 1.0 / np.append(spacing, spacing[-1]) ** 2
        self._state: dict[str, Any] | None = None

    @property
    def s_end(self) -> float:
        """Phase at the end of the demonstrated motion, ``exp(-alpha_s)``."""
        return float(np.exp(-self.alpha_s))

    # ----------------------------------------------------------------------------- basis, fit
    def basis(self, s: np.ndarray) -> np.ndarray:
        """Regression features ``s psi_i(s) / sum_j psi_j(s)``, shape ``(..., n_basis)``."""
        s = np.asarray(s, dtype=float)[..., None]
        psi = np.exp(-self.widths * (s - self.centers) ** 2)
        return s * psi / np.maximum(np.sum(psi, axis=-1, keepdims=True), 1e-300)

    def forcing(self, s: np.ndarray) -> np.ndarray:
        """Forcing term ``[f_p, f_o]`` (..., 6) at phase ``s``."""
        self._check_fitted()
        return self.basis(s) @ self.weights_

    def fit(
        self,
        demonstrations: Demonstration | Sequence[Demonstration],
        object_poses: Sequence[Pose] | None = None,
    ) -> CartesianDMP:
        """Learn weights, mean start, goal and duration from one or more demonstrations.

        Args:
            demonstrations: Demonstrations in the base frame when ``object_poses`` is given,
                otherwise already in the DMP frame ``F`` (see :meth:`Demonstration.in_frame`).
            object_poses: Base-frame object pose at each demonstration, one per demonstration.

        Returns:
            self.
        """
        if isinstance(demonstrations, Demonstration):
            demonstrations = [demonstrations]
        demos = list(demonstrations)
        if not demos or not all(isinstance(d, Demonstration) for d in demos):
            raise ValueError("demonstrations must be a non-empty sequence of Demonstration")
        if object_poses is not None:
            if len(object_poses) != len(demos):
                raise ValueError(
                    f"object_poses has {len(object_poses)} entries for {len(demos)} demonstrations"
                )
            demos = [d.in_frame(pose) for d, pose in zip(demos, object_poses, strict=True)]

        features, targets = [], []
        for d in demos:
            t = d.times - d.times[0]
            tau = t[-1]
            y, q = d.positions, d.quaternions
            dy = np.gradient(y, t, axis=0)
            ddy = np.gradient(dy, t, axis=0)
            dq = np.gradient(q, t, axis=0)
            omega = 2.0 * quat_multiply(dq, quat_conjugate(q))[:, :3]
            domega = np.gradient(omega, t, axis=0)
            f_p = tau**2 * ddy - self.alpha_z * (self.beta_z * (y[-1] - y) - tau * dy)
            e_o = quat_error(q[-1], q)
            f_o = tau**2 * domega - self.alpha_z * (self.beta_z * e_o - tau * omega)
            features.append(self.basis(np.exp(-self.alpha_s * t / tau)))
            targets.append(np.hstack([f_p, f_o]))
        phi = np.vstack(features)
        target = np.vstack(targets)
        n = phi.shape[0]
        gram = phi.T @ phi / n + self.regularization * np.eye(self.n_basis)
        self.weights_ = np.linalg.solve(gram, phi.T @ target / n)

        self.start_position_ = np.mean([d.positions[0] for d in demos], axis=0)
        self.goal_position_ = np.mean([d.positions[-1] for d in demos], axis=0)
        self.start_quaternion_ = _mean_quaternion(np.array([d.quaternions[0] for d in demos]))
        self.goal_quaternion_ = _mean_quaternion(np.array([d.quaternions[-1] for d in demos]))
        self.tau_ = float(np.mean([d.duration for d in demos]))
        self.n_demonstrations_ = len(demos)
        self._state = None
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise RuntimeError("CartesianDMP is not fitted: call fit() or from_dict() first")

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
            progress: Where in the skill to start, in [0, 1): the phase ``s = exp(-alpha_s
                progress)`` and the clock ``progress * tau``. Resuming an interrupted skill
                from ``start_pose`` = the setpoint it was interrupted at: the forcing term
                goes on from that phase, the attractor pulls towards the same goal.
        """
        self._check_fitted()
        if not 0.0 <= progress < 1.0:
            raise ValueError(f"progress must lie in [0, 1), got {progress}")
        if object_pose is None:
            p_f, q_f = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        else:
            p_f, q_f = _check_pose(object_pose, "object_pose")
        tau = self.tau_ if tau is None else _check_positive(tau, "tau")
        if start_pose is None:
            y, q = self.start_position_.copy(), self.start_quaternion_.copy()
        else:
            y, q = pose_in_frame(*_check_pose(start_pose, "start_pose"), p_f, q_f)
        if goal_pose is None:
            g, q_g = self.goal_position_.copy(), self.goal_quaternion_.copy()
        else:
            g, q_g = pose_in_frame(*_check_pose(goal_pose, "goal_pose"), p_f, q_f)
        z, eta = np.zeros(3), np.zeros(3)
        if start_twist is not None:
            twist = np.asarray(start_twist, dtype=float)
            if twist.shape != (6,) or not np.all(np.isfinite(twist)):
                raise ValueError(f"start_twist must be a finite (6,) array, got {twist.shape}")
            q_f_inv = quat_conjugate(q_f)
            z = tau * quat_rotate(q_f_inv, twist[:3])
            eta = tau * quat_rotate(q_f_inv, twist[3:])
        self._state = {
            "frame": (p_f, q_f),
            "frame_matrix": quat_to_matrix(q_f),
            "tau": tau,
            "goal": (g, q_g),
            "y": y,
            "z": z,
            "q": q,
            "eta": eta,
            "s": float(np.exp(-self.alpha_s * progress)),
            "t": progress * tau,
        }

    def _tracking_scalar(self, tracking_error: Any) -> float:
        e = np.asarray(tracking_error, dtype=float)
        if not np.isfinite(e).all():
            raise ValueError("tracking_error contains NaN or inf")
        if e.shape == ():
            if e < 0.0:
                raise ValueError(f"tracking_error must be >= 0 (m), got {float(e)}")
            return float(e)
        if e.shape == (6,):
            # sqrt(v @ v) is what np.linalg.norm computes on a vector, minus its overhead;
            # np.hypot stays (math.hypot can differ in the last bit)
            e_p, e_o = e[:3], e[3:]
            e_rot = self.rotation_weight * math.sqrt(e_o @ e_o)
            return float(np.hypot(math.sqrt(e_p @ e_p), e_rot))
        raise ValueError(
            "tracking_error must be a scalar >= 0 (m) or a (6,) array "
            f"[position error (m), orientation error (rad)], got shape {e.shape}"
        )

    def step(
        self, dt: float, tracking_error: float | np.ndarray = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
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
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        dt = _check_positive(dt, "dt")
        e = self._tracking_scalar(tracking_error)
        st = self._state
        tau = st["tau"]
        g, q_g = st["goal"]
        y, z, q, eta, s = st["y"], st["z"], st["q"], st["eta"], st["s"]
        n_sub = max(1, int(np.ceil(dt / self.max_substep - 1e-9)))
        h = dt / n_sub
        decay = np.exp(-self.alpha_s * h / (tau * (1.0 + self.alpha_err * e)))
        y, z, q, eta, s = _integrate(
            self.alpha_z, self.beta_z, self.centers, self.widths, self.weights_,
            g, q_g, y, z, q, eta, s, h / tau, float(decay), n_sub, self.s_end,
        )  # fmt: skip
        st.update(y=y, z=z, q=q, eta=eta, s=s, t=st["t"] + dt)
        return self._output()

    def _output(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        st = self._state
        p_f, q_f = st["frame"]
        rot = st["frame_matrix"]  # a matrix product is cheaper than quat_rotate per call
        p = p_f + rot @ st["y"]
        q = quat_multiply(q_f, st["q"])
        return p, q, rot @ st["z"] / st["tau"], rot @ st["eta"] / st["tau"], float(st["s"])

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
        duration = self._state["tau"] if duration is None else _check_positive(duration, "duration")
        n = int(round(duration / _check_positive(dt, "dt")))
        keys = ("position", "quaternion", "linear_velocity", "angular_velocity", "s")
        out: dict[str, list] = {k: [] for k in (*keys, "t", "progress")}
        for _ in range(n):
            for k, v in zip(keys, self.step(dt, tracking_error), strict=True):
                out[k].append(v)
            out["t"].append(self._state["t"])
            out["progress"].append(self.progress)
        return {k: np.asarray(v) for k, v in out.items()}

    @property
    def s(self) -> float:
        """Current phase (1 at reset)."""
        return 1.0 if self._state is None else float(self._state["s"])

    @property
    def tau(self) -> float:
        """Duration scale of the current execution (s)."""
        if self._state is None:
            self._check_fitted()
            return self.tau_
        return float(self._state["tau"])

    @property
    def time(self) -> float:
        """Seconds integrated since :meth:`reset`."""
        return 0.0 if self._state is None else float(self._state["t"])

    @property
    def progress(self) -> float:
        """``min(1, ln(s) / ln(s_end))`` in [0, 1], monotone in time; 1 after ``tau`` nominal s."""
        return float(min(1.0, -math.log(max(self.s, 1e-300)) / self.alpha_s))

    @property
    def done(self) -> bool:
        """Progress is 1, the pose is within the goal tolerances (m, rad) and the velocities
        within the same numbers per second (m/s, rad/s).

        Velocities are ``z / tau`` and ``eta / tau``: bounding the scaled ``z`` itself would
        ask a slow skill (large ``tau``) to be far stiller than a quick one.
        """
        if self._state is None or self.progress < 1.0:
            return False
        st = self._state
        g, q_g = st["goal"]
        tau = st["tau"]
        return bool(
            np.linalg.norm(g - st["y"]) <= self.goal_tolerance
            and np.linalg.norm(st["z"]) / tau <= self.goal_tolerance
            and np.linalg.norm(quat_error(q_g, st["q"])) <= self.rotation_tolerance
            and np.linalg.norm(st["eta"]) / tau <= self.rotation_tolerance
        )

    def goal_pose(self) -> Pose:
        """Goal of the current execution, base frame."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return pose_compose(*self._state["frame"], *self._state["goal"])

    # --------------------------------------------------------------------------- persistence
    _HYPER = (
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
    _FITTED = {
        "weights_": None,
        "start_position_": (3,),
        "start_quaternion_": (4,),
        "goal_position_": (3,),
        "goal_quaternion_": (4,),
    }

    def to_dict(self, json_compatible: bool = False) -> dict[str, Any]:
        """Plain data (arrays, floats, ints, str) with ``format_version``; lists if JSON wanted.

        ``np.savez(path, **dmp.to_dict())`` and ``json.dump(dmp.to_dict(True), f)`` both work;
        :meth:`from_dict` reads either back.
        """
        self._check_fitted()
        d: dict[str, Any] = {
            "format_version": FORMAT_VERSION,
            "kind": "CartesianDMP",
            "n_basis": self.n_basis,
        }
        d.update({k: float(getattr(self, k)) for k in self._HYPER})
        for k in self._FITTED:
            arr = np.array(getattr(self, k), dtype=float)
            d[k] = arr.tolist() if json_compatible else arr
        d["tau_"] = float(self.tau_)
        d["n_demonstrations_"] = int(self.n_demonstrations_)
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CartesianDMP:
        """Rebuild a fitted DMP from :meth:`to_dict` output (also a loaded ``npz``)."""

        def scalar(key: str) -> Any:
            if key not in data:
                raise ValueError(f"CartesianDMP data is missing key {key!r}")
            return np.asarray(data[key]).item()

        version = scalar("format_version")
        if version != FORMAT_VERSION:
            raise ValueError(
                f"unsupported CartesianDMP format_version {version}, expected {FORMAT_VERSION}"
            )
        if scalar("kind") != "CartesianDMP":
            raise ValueError(f"data is of kind {scalar('kind')!r}, expected 'CartesianDMP'")
        dmp = cls(n_basis=int(scalar("n_basis")), **{k: float(scalar(k)) for k in cls._HYPER})
        for key, shape in cls._FITTED.items():
            if key not in data:
                raise ValueError(f"CartesianDMP data is missing key {key!r}")
            arr = np.asarray(data[key], dtype=float)
            shape = (dmp.n_basis, 6) if shape is None else shape
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"{key} must be a finite array of shape {shape}, got {arr.shape}")
            setattr(dmp, key, arr)
        for key in ("start_quaternion_", "goal_quaternion_"):
            setattr(dmp, key, quat_normalize(check_quaternion(getattr(dmp, key), key)))
        dmp.tau_ = _check_positive(scalar("tau_"), "tau_")
        dmp.n_demonstrations_ = int(scalar("n_demonstrations_"))
        return dmp


def _integrate(
    a: float,
    b: float,
    centers: np.ndarray,
    widths: np.ndarray,
    weights: np.ndarray,
    g: np.ndarray,
    q_g: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    q: np.ndarray,
    eta: np.ndarray,
    s: float,
    k: float,
    decay: float,
    n_sub: int,
    s_end: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """``n_sub`` semi-implicit Euler substeps of ``h = k tau`` (velocities first, then poses).

    Written on Python floats: numpy's per-call overhead on 3- and 4-vectors made this loop
    ~10x slower, and it runs every control period. Same maths as :class:`CartesianDMP`.
    """
    gx, gy, gz = g.tolist()
    gqx, gqy, gqz, gqw = q_g.tolist()
    yx, yy, yz = y.tolist()
    zx, zy, zz = z.tolist()
    qx, qy, qz, qw = q.tolist()
    ex, ey, ez = eta.tolist()
    no_force = [0.0] * 6
    for _ in range(n_sub):
        if s >= s_end:
            psi = np.exp(-widths * (s - centers) ** 2)
            f = ((s / max(float(psi.sum()), 1e-300)) * psi @ weights).tolist()
        else:  # beyond the demonstrated phase: no forcing (see CartesianDMP)
            f = no_force
        # orientation error 2 log(q_g * conj(q)), shorter way
        cx = -gqw * qx + qw * gqx - (gqy * qz - gqz * qy)
        cy = -gqw * qy + qw * gqy - (gqz * qx - gqx * qz)
        cz = -gqw * qz + qw * gqz - (gqx * qy - gqy * qx)
        cw = gqw * qw + gqx * qx + gqy * qy + gqz * qz
        if cw < 0.0:
            cx, cy, cz, cw = -cx, -cy, -cz, -cw
        sin_half = math.sqrt(cx * cx + cy * cy + cz * cz)
        scale = 2.0 * math.atan2(sin_half, min(cw, 1.0)) / sin_half if sin_half > 1e-12 else 2.0
        zx += k * (a * (b * (gx - yx) - zx) + f[0])
        zy += k * (a * (b * (gy - yy) - zy) + f[1])
        zz += k * (a * (b * (gz - yz) - zz) + f[2])
        ex += k * (a * (b * scale * cx - ex) + f[3])
        ey += k * (a * (b * scale * cy - ey) + f[4])
        ez += k * (a * (b * scale * cz - ez) + f[5])
        yx += k * zx
        yy += k * zy
        yz += k * zz
        # q <- exp(h / (2 tau) eta) * q
        vx, vy, vz = 0.5 * k * ex, 0.5 * k * ey, 0.5 * k * ez
        half = math.sqrt(vx * vx + vy * vy + vz * vz)
        sc = math.sin(half) / half if half > 1e-12 else 1.0
        dx, dy, dz, dw = vx * sc, vy * sc, vz * sc, math.cos(half)
        qx, qy, qz, qw = (
            dw * qx + qw * dx + (dy * qz - dz * qy),
            dw * qy + qw * dy + (dz * qx - dx * qz),
            dw * qz + qw * dz + (dx * qy - dy * qx),
            dw * qw - (dx * qx + dy * qy + dz * qz),
        )
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
        s *= decay
    return (
        np.array([yx, yy, yz]),
        np.array([zx, zy, zz]),
        np.array([qx, qy, qz, qw]),
        np.array([ex, ey, ez]),
        s,
    )


def _mean_quaternion(qs: np.ndarray) -> np.ndarray:
    """Sign-aligned normalised mean of nearby unit quaternions (N, 4)."""
    qs = qs * np.where(qs @ qs[0] < 0.0, -1.0, 1.0)[:, None]
    return quat_normalize(np.mean(qs, axis=0))
