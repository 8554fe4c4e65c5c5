"""The Monitor: experts -> fusion rule -> majority filter, one call per monitor tick.

Any task executor can drive it::

    monitor = Monitor({"vlm": vlm_expert, "gmr": gmr_expert})
    monitor.reset("pour")
    decision = monitor.step(Observation(t, "pour", description, progress, features, frame))

An expert is anything with a ``name``, ``reset(skill)`` and ``step(obs) -> ExpertOutput``
(:class:`Expert`), so a third expert plugs in without changing this module. ``reset(skill)``
starts a skill execution: every expert forgets its held state and the majority filter empties,
since the paper evaluates and filters each skill execution on its own.

Beside the anomaly, the monitor confirms an unfamiliar setup (:attr:`Decision.unfamiliar`,
:mod:`detectors.competence`) through a majority filter of its own: this tick is unfamiliar when
an expert withheld part of its vote on input it was never taught, or when every expert is
silent (confidence 0) and one of them reports unfamiliar input.

Before the experts judge, the monitor checks the sensors (:mod:`detectors.sensor_health`): an
expert fed by a failing sensor (its ``sensors`` attribute names what it reads: the VLM the
camera, the GMR the wrist) abstains this tick, and the decision lists the fault
(:attr:`Decision.sensor_faults`): it does not see the observation, so what it keeps from tick
to tick is never judged from a failing input. When failing sensors leave no expert that can
judge, the decision says so, confirmed by a third majority filter (:attr:`Decision.blind`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from detectors.contracts import Decision, ExpertOutput, Observation
from detectors.filters import MajorityFilter
from detectors.fusion import get_fusion
from detectors.gmr_expert import GMRExpert
from detectors.manifest import MonitorManifest, build_experts, load_manifest
from detectors.second_reading import ArmForceReading
from detectors.sensor_health import HealthLimits, SensorFault, SensorHealth
from detectors.shipped import resolve_model_dir
from detectors.taught import TAUGHT_FILE, load_taught, refit_with_taught
from detectors.vlm import VLMExpert, check_frame
from detectors.vlm_adapt import RecordedFrames, adapt_vlm_model

_PROGRESS_TOL = 1e-6


@runtime_checkable
class Expert(Protocol):
    """What the Monitor needs from an expert."""

    name: str

    def reset(self, skill: str) -> None:
        """Start monitoring ``skill``; raise ValueError if the expert does not know it."""

    def step(self, obs: Observation) -> ExpertOutput:
        """Judge one tick; abstain (:meth:`ExpertOutput.abstain`) without input."""


def default_tie_order(names: Sequence[str]) -> tuple[str, ...]:
    """The paper's tie rule generalised: "vlm" first, then the others in the given order."""
    return tuple(sorted(names, key=lambda n: n != "vlm"))


class Monitor:
    """Mixture-of-experts anomaly monitor.

    Args:
        experts: Experts by name (the names appear in decisions and set the tie order).
        fusion: Name of a registered fusion rule ("winner_takes_all", "weighted").
        window: Majority-filter window in ticks (the paper: 8).
        tie_order: Expert names in tie-break priority; default: "vlm" first, then the rest in
            mapping order (the paper's ``C_VLM >= C_GMM`` rule).
        frame_shape: If given, every frame must have exactly this (H, W, 3) shape.
        health: The limits of the sensor checks (:class:`~detectors.sensor_health.HealthLimits`;
            default: the camera's age limit is the VLM expert's ``max_frame_age``, none
            without one); None: no sensor checks.
    """

    def __init__(
        self,
        experts: Mapping[str, Expert],
        fusion: str = "winner_takes_all",
        window: int = 8,
        tie_order: Sequence[str] | None = None,
        frame_shape: tuple[int, int, int] | None = None,
        health: HealthLimits | None = HealthLimits(),
    ) -> None:
        if not experts:
            raise ValueError("Monitor needs at least one expert")
        for name, ex in experts.items():
            if not isinstance(ex, Expert):
                raise ValueError(
                    f"expert {name!r} ({type(ex).__name__}) lacks name/reset(skill)/step(obs)"
                )
        self.experts = dict(experts)
        self.fusion_name = fusion
        self._fuse = get_fusion(fusion)
        order = default_tie_order(list(self.experts)) if tie_order is None else tuple(tie_order)
        if sorted(order) != sorted(self.experts):
            raise ValueError(
                f"tie_order {list(order)} must name every expert exactly once: "
                f"{sorted(self.experts)}"
            )
        self.tie_order = order
        self.filter = MajorityFilter(window)
        self.unfamiliar_filter = MajorityFilter(window)
        self.blind_filter = MajorityFilter(window)
        self.health = None if health is None else SensorHealth(_with_frame_age(health, experts))
        self._read_force_twice()
        self.frame_shape = None if frame_shape is None else tuple(frame_shape)
        self.skill: str | None = None
        self._last_t: float | None = None  # s, this execution's latest tick
        self.manifest: MonitorManifest | None = None  # when built from a model directory

    @classmethod
    def from_directory(
        cls,
        directory: str | Path,
        experts: Sequence[str] | None = None,
        inference_threads: int | None = 1,
    ) -> Monitor:
        """The task's monitor from a model directory (``models/TASK``), every skill included,
        with the fusion, window and tie order it was evaluated with.

        Args:
            directory: A model directory with ``monitor.json``, ``gmr.npz`` and ``vlm.pt``, or
                a shipped task's name (``"pouring"``, ``"box_grasping"``: the models that come
                with the package, :func:`detectors.shipped.resolve_model_dir`).
            experts: Which experts (default: the manifest's, e.g. ``("gmr", "vlm")``).
            inference_threads: torch intra-op threads for the VLM (one per process is right
                for per-frame inference: torch's default of one per core spins against other
                processes); None leaves torch's setting alone.

        Returns:
            A monitor whose :meth:`expects` describes its inputs (from the manifest).
        """
        manifest = load_manifest(resolve_model_dir(directory))
        built = build_experts(manifest, experts, inference_threads)
        monitor = cls(
            built,
            fusion=manifest.settings["fusion"],
            window=int(manifest.settings["window"]),
            tie_order=manifest.tie_order(list(built)),
            frame_shape=manifest.frame_shape() if "vlm" in built else None,
        )
        monitor.manifest = manifest
        return monitor

    def expects(self) -> dict[str, dict]:
        """What to feed each skill's observations: per skill id, its feature groups (shape,
        and with a manifest unit, frame and meaning), its description, the VLM's expected
        states and the frame shape. From the manifest when built from a directory, else from
        the experts' models (shapes only)."""
        if self.manifest is not None:
            return self.manifest.expects()
        out: dict[str, dict] = {}
        gmr_models = getattr(self.experts.get("gmr"), "models", {})
        for skill, model in gmr_models.items():
            groups = (*model.spec.inputs, *model.spec.output_groups)
            out.setdefault(skill, {})["features"] = {
                g: {"shape": [int(model.group_dims[g])]} for g in groups
            }
        vlm = self.experts.get("vlm")
        for skill, table in getattr(vlm, "expected", {}).items():
            out.setdefault(skill, {})["expected_states"] = [
                [lo, hi, sorted(c)] for lo, hi, c in table.intervals
            ]
        for entry in out.values():
            entry["frame_shape"] = self.frame_shape
        return out

    def set_max_frame_age(self, seconds: float | None) -> None:
        """How old the camera's latest frame may be (s; None: no limit) before the VLM
        abstains and the monitor names the camera failing: every VLM expert's
        ``max_frame_age`` and the sensor check's. Three camera periods are recommended
        (:data:`detectors.vlm.RECOMMENDED_FRAME_PERIODS`)."""
        for expert in self.experts.values():
            if isinstance(expert, VLMExpert):
                expert.max_frame_age = None if seconds is None else float(seconds)
        if self.health is not None:
            limits = replace(self.health.limits, max_frame_age=seconds)
            self.health.limits = limits

    def set_bias_check(self, force: float | None, seconds: float = 0.2) -> None:
        """Check the wrist against the arm's own estimate of the force (observations with
        the feature group ``arm_force``, :mod:`detectors.sensor_health`): the wrist is named
        biased, and the GMR abstains, once the gap between the two readings moved ``force``
        N plus 2 % of the force, as a median over ``seconds`` s; until then the GMR calls a
        force modality anomalous only where both readings are
        (:mod:`detectors.second_reading`). Set ``force`` above the
        estimate's own error on your arm (a Panda's errs by 1.4-1.7 N at rest); None: no
        check (the default)."""
        if force is not None and not (math.isfinite(force) and force > 0.0):
            raise ValueError(f"bias check: force must be a number of newtons > 0, got {force}")
        if not (math.isfinite(seconds) and seconds > 0.0):
            raise ValueError(f"bias check: seconds must be > 0, got {seconds}")
        if self.health is not None:
            limits = replace(self.health.limits, bias_force=force, bias_time=float(seconds))
            self.health.limits = limits
        self._read_force_twice()

    def _read_force_twice(self) -> None:
        """Where the bias check trusts the arm's estimate of the force, the GMR experts judge
        their force modalities on it too, and call them anomalous only where both readings
        are (:mod:`detectors.second_reading`); else on the wrist alone."""
        on = self.health is not None and self.health.limits.bias_force is not None
        for expert in self.experts.values():
            if isinstance(expert, GMRExpert):
                expert.second_force = ArmForceReading() if on else None

    def replace_expert(self, name: str, expert: Expert) -> None:
        """Put ``expert`` in place of the expert called ``name`` (e.g. a GMR expert refitted
        on your executor's executions, :meth:`GMRExpert.refit`); fusion, filter and tie order
        stay. Call before a skill starts: ``reset`` begins its execution afresh."""
        if name not in self.experts:
            raise ValueError(
                f"no expert {name!r} to replace; the monitor has {sorted(self.experts)}"
            )
        if not isinstance(expert, Expert):
            raise ValueError(
                f"expert {name!r} ({type(expert).__name__}) lacks name/reset(skill)/step(obs)"
            )
        self.experts[name] = expert
        self._read_force_twice()

    def adapt(
        self,
        executions: Mapping[str, Sequence[Mapping[str, np.ndarray]]],
        frames: RecordedFrames | None = None,
        seed: int = 0,
    ) -> Monitor:
        """This monitor taught a new setup from nominal executions of your own executor.

        The GMR expert is fitted again on what it was taught (the model directory's
        ``taught.npz``) with ``executions`` added. The VLM expert's expected states g(s) are
        widened where ``frames`` show a class of a skill outside its interval, and its network
        is fine-tuned on them, labelled by progress, where it still reads some anomalous with
        confidence (:mod:`detectors.vlm_adapt`); :meth:`expects` reports the widened g(s).
        Fusion, filter and tie order stay. What ``moe-demo
        adapt`` does with simulated runs (docs/monitor-api.md, Adapting to your setup).

        Args:
            executions: Per skill id, nominal executions, each a mapping feature group ->
                ``(T, d)`` array (the groups and units of :meth:`expects`).
            frames: Those executions' camera frames with their descriptions, skills and
                progress, each execution's in the order they were taken; None leaves the
                VLM as it is.
            seed: Seed of the refit's k-means and of the fine-tune's batch order.

        Raises:
            ValueError: A monitor not built from a model directory with ``taught.npz`` (the
                GMR would forget what it was taught), or an unknown skill.
        """
        if self.manifest is None or not (self.manifest.path.parent / TAUGHT_FILE).exists():
            raise ValueError(
                "Monitor.adapt needs the taught executions of a model directory "
                "(Monitor.from_directory on one with taught.npz; `moe-demo train TASK "
                "--taught-only` writes it)"
            )
        taught = load_taught(self.manifest.path.parent / TAUGHT_FILE)
        experts = dict(self.experts)
        if "gmr" in experts:
            experts["gmr"] = refit_with_taught(experts["gmr"], taught, executions, seed)
        vlm = experts.get("vlm")
        manifest = self.manifest
        if frames is not None and vlm is not None:
            adapted = adapt_vlm_model(vlm.model, frames, vlm.expected, seed=seed)
            experts["vlm"] = VLMExpert(
                adapted.model, adapted.expected, max_frame_age=vlm.max_frame_age
            )
            manifest = manifest.with_expected_states(adapted.expected)
        monitor = Monitor(
            experts,
            fusion=self.fusion_name,
            window=self.filter.window,
            tie_order=self.tie_order,
            frame_shape=self.frame_shape,
            health=None if self.health is None else self.health.limits,
        )
        monitor.manifest = manifest
        return monitor

    def reset(self, skill: str) -> None:
        """Start a skill execution (ValueError if an expert does not know ``skill``)."""
        for ex in self.experts.values():
            ex.reset(skill)
        self.filter.reset()
        self.unfamiliar_filter.reset()
        self.blind_filter.reset()
        if self.health is not None:
            self.health.reset()
        self.skill = skill
        self._last_t = None

    def step(self, obs: Observation) -> Decision:
        """Fuse the experts' outputs for one tick and filter.

        A skill id different from the last ``reset`` starts that skill (as ``reset`` would).

        Raises:
            ValueError: A field of the wrong kind (``t`` not a number, ``features`` not a
                mapping, ...), a tick earlier than the previous one of this execution (ticks
                come in time order; ``reset`` starts an execution), NaN/inf or non-numeric
                features, progress outside [0, 1], a frame that
                is not (H, W, 3) uint8 (or not ``frame_shape``), a ``tcp_pose_base`` that is not
                a finite position and quaternion, an unknown skill, an expert's
                own refusal (e.g. a missing feature group, a frame smaller than the VLM's
                input), an expert confidence that is not a number in [0, 1].
        """
        _check_kinds(obs)
        if obs.skill != self.skill:
            self.reset(obs.skill)
        self._validate(obs)
        if self._last_t is not None and obs.t < self._last_t:
            raise ValueError(
                f"observation time t = {obs.t} s is before the previous tick's {self._last_t} s "
                f"in this execution of {obs.skill!r}: ticks must come in time order (call "
                "reset(skill) to start a new execution, e.g. a new episode)"
            )
        self._last_t = float(obs.t)
        faults = self.health.check(obs) if self.health is not None else ()
        outs = self._judge(obs, faults)
        stale = _check_outputs(outs)
        blind = any(o.sensor_fault for o in outs.values()) and all(
            o.confidence == 0.0 for o in outs.values()
        )
        raw, conf, who = self._fuse(outs, self.tie_order)
        parts = tuple(u for out in outs.values() for u in out.unfamiliar)
        unfamiliar_raw = bool(parts) and (
            any(u.withheld for u in parts) or all(o.confidence == 0.0 for o in outs.values())
        )
        return Decision(
            anomaly=self.filter(raw),
            raw=bool(raw),
            confidence=float(conf),
            expert=who,
            experts=outs,
            stale=stale,
            unfamiliar=self.unfamiliar_filter(unfamiliar_raw),
            unfamiliarities=parts,
            sensor_faults=faults,
            blind=self.blind_filter(blind),
        )

    def _judge(self, obs: Observation, faults: tuple[SensorFault, ...]) -> dict[str, ExpertOutput]:
        """Every expert's output this tick; one fed by a failing sensor abstains without
        seeing the observation (what it holds, e.g. the GMR's start context, is never judged
        from a failing input)."""
        outs = {}
        for name, expert in self.experts.items():
            # A fault held from an earlier reading (a spike) leaves this tick's reading sound.
            sensors = getattr(expert, "sensors", ())
            reads = [f for f in faults if f.sensor in sensors and not f.held]
            if not reads:
                outs[name] = expert.step(obs)
                continue
            outs[name] = ExpertOutput.sensor_abstain(reads[0])
        return outs

    def _validate(self, obs: Observation) -> None:
        p = obs.progress
        if not (-_PROGRESS_TOL <= p <= 1.0 + _PROGRESS_TOL):  # also False for NaN
            raise ValueError(f"observation progress must be in [0, 1], got {p}")
        if not math.isfinite(obs.t):
            raise ValueError(f"observation time t must be finite, got {obs.t}")
        for g, v in obs.features.items():
            a = v if isinstance(v, np.ndarray) else np.asarray(v)
            if a.dtype.kind not in "fiu" or not np.isfinite(a).all():
                raise ValueError(f"feature group {g!r} contains NaN, inf or non-numbers: {a}")
        if obs.off_course:
            # A misspelt group would leave the pose judged against the course without a word.
            unknown = [g for g in obs.off_course if g not in obs.features]
            if unknown:
                raise ValueError(
                    f"observation off_course names feature groups {list(obs.off_course)!r}, "
                    f"not all of them in its features {sorted(obs.features)}: give a tuple of "
                    "the observation's own group names (e.g. ('pos_rel', 'rot_rel'))"
                )
        if obs.frame is not None:
            check_frame(obs.frame, self.frame_shape)
        if obs.tcp_pose_base is not None:
            _check_pose(obs.tcp_pose_base)


def _check_pose(pose: object) -> None:
    """Refuse a base-frame hand pose that is not a finite position (3,) and unit quaternion
    (4,)."""
    ok = isinstance(pose, (tuple, list)) and len(pose) == 2
    if ok:
        pos, quat = (np.asarray(v) for v in pose)
        ok = (
            pos.shape == (3,)
            and quat.shape == (4,)
            and pos.dtype.kind in "fiu"
            and quat.dtype.kind in "fiu"
            and bool(np.isfinite(pos).all() and np.isfinite(quat).all())
            and abs(float(np.linalg.norm(quat)) - 1.0) <= 1e-3
        )
    if not ok:
        raise ValueError(
            "observation tcp_pose_base must be None or (position (3,) m, unit quaternion (4,) "
            f"x, y, z, w), finite, got {pose!r:.80}"
        )


def _with_frame_age(health: HealthLimits, experts: Mapping[str, Expert]) -> HealthLimits:
    """``health`` with the camera's age limit of the VLM experts when it names none."""
    if health.max_frame_age is not None:
        return health
    ages = [getattr(ex, "max_frame_age", None) for ex in experts.values()]
    ages = [a for a in ages if a is not None]
    return replace(health, max_frame_age=min(ages)) if ages else health


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


# What each Observation field must be: (field, check, what to say).
_KINDS = (
    ("t", _is_number, "a number of seconds"),
    ("skill", lambda v: isinstance(v, str), "a skill id (str)"),
    ("description", lambda v: isinstance(v, str), "the skill's description (str)"),
    ("progress", _is_number, "a number in [0, 1]"),
    ("features", lambda v: isinstance(v, Mapping), "a mapping of feature group -> array"),
    ("off_course", lambda v: isinstance(v, (tuple, list)), "a tuple of feature group names"),
)


def _check_kinds(obs: Observation) -> None:
    """Refuse an observation field of the wrong kind with a ValueError that names it (not the
    TypeError or AttributeError a later use of it would raise)."""
    if not isinstance(obs, Observation):
        raise ValueError(f"Monitor.step takes an Observation, got {type(obs).__name__}")
    for name, ok, expected in _KINDS:
        value = getattr(obs, name)
        if not ok(value):
            raise ValueError(
                f"observation field {name!r} must be {expected}, got {type(value).__name__} "
                f"({value!r:.60})"
            )


def _check_outputs(outs: Mapping[str, ExpertOutput]) -> tuple[str, ...]:
    """Refuse an expert confidence outside [0, 1] (or NaN); return the names of stale experts.

    The experts here check their own numbers; this guards the fusion against any third-party
    expert, since a NaN confidence would lose every comparison and pass as "not confident".
    """
    stale = ()
    for name, out in outs.items():
        c = out.confidence
        if not 0.0 <= c <= 1.0:  # also False for NaN
            raise ValueError(
                f"expert {name!r} returned confidence {c}; expected a number in [0, 1]"
            )
        if out.stale:
            stale += (name,)
    return stale
