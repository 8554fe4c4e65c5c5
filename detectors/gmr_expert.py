"""The GMR expert: thresholded Mahalanobis distances turned into P and C (paper eqs. 3-5).

Per output modality ``m`` (e.g. force, relative distance)::

    epsilon_m = D_M,m / D_max,m^k,   k = argmax_k P(k | xi_I)
    P_m = anomaly  iff  epsilon_m > 1                                         (eq. 4)
    C_m = sigma(-alpha (epsilon_m - 1))    if epsilon_m > 1
          sigma( alpha_n (epsilon_m - 1))  otherwise,   sigma(x) = 1 / (1 + e^x)  (eq. 5)

Note the paper's sigma has ``+x`` in the exponent, so C is 0.5 at the threshold and grows
towards 1 the farther epsilon is from it, on either side. The paper has one alpha for both
sides (``alpha_n = alpha``, the default). A "normal" verdict's confidence cannot exceed
``sigma(-alpha_n)`` (epsilon >= 0), 0.88 at alpha 2, however often such verdicts are right, and
one alpha cannot fit both sides when the alarms' margins are ten times the normal ones
(pouring's validation ticks, docs/models.md); so ``alpha_normal`` may set the normal side's
scale on its own, calibrated on held-out ticks like alpha. The expert reports an anomaly if any
modality does; C is the highest C among anomalous modalities, or the highest overall when none is
anomalous.

A modality that outputs a feature group the observation marks off the course
(:attr:`detectors.contracts.Observation.off_course`: a pose held away from the course by the
executor's design) is left out of P and C; the expert abstains when it would condition on such
a group or has no modality left.

Competence (:mod:`detectors.competence`): on a skill execution's first judged tick, a context
modality (the task's ``gmr.context``) whose epsilon exceeds 1 makes the setup unfamiliar,
unless the context is a taught anomaly's (:class:`~detectors.competence.TaughtContexts`, e.g.
the empty bottle's weight); every modality out of range on that tick is then out of its taught
context. An out-of-context modality is left out of P and C for the rest of the execution, as
an off-course one is, and reported each tick in :attr:`ExpertOutput.unfamiliar` with how far
beyond its threshold it lay, in its unit; the expert abstains when no modality is left. A
familiar context modality whose reading is unchanged since the first tick casts no anomaly
vote (it was judged there).

Two readings of the force (:mod:`detectors.second_reading`): with :attr:`GMRExpert.second_force`
set (the monitor sets it where its bias check trusts the arm's joint-torque estimate), a
modality whose groups are all force-derived (``force``, ``force_change``, ``held_weight``) is
scored on the wrist's and on the arm's reading, and its distance is the smaller one: anomalous
only where both readings are. Both distances are in the details (``MODALITY/D_M_wrist``,
``MODALITY/D_M_arm``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from detectors.competence import TaughtContexts, Unfamiliarity, beyond_threshold
from detectors.contracts import ExpertOutput, Observation
from detectors.gmr import GMRModel, GMRSpec, GMRStep, fit_gmr
from detectors.second_reading import SECOND_GROUPS, ArmForceReading


def paper_sigma(x: float) -> float:
    """The paper's sigmoid, ``1 / (1 + e^x)`` (note the sign), computed without overflow."""
    if x >= 0.0:
        ex = math.exp(-x)
        return ex / (1.0 + ex)
    return 1.0 / (1.0 + math.exp(x))


def gmr_confidence(
    epsilon: float, alpha: float, alpha_normal: float | None = None
) -> tuple[bool, float]:
    """Eqs. 4-5 for one modality.

    Args:
        epsilon: ``D_M / D_max^k`` (dimensionless, >= 0).
        alpha: Confidence scale, >= 0 (both sides, or the anomaly side only).
        alpha_normal: The normal side's scale (epsilon <= 1); None: ``alpha`` (the paper).

    Returns:
        ``(P, C)``: anomaly iff ``epsilon > 1``; C in [0.5, 1).
    """
    if epsilon > 1.0:
        return True, paper_sigma(-alpha * (epsilon - 1.0))
    scale = alpha if alpha_normal is None else alpha_normal
    return False, paper_sigma(scale * (epsilon - 1.0))


class _Plan(NamedTuple):
    """What :meth:`GMRExpert.step` needs for one skill, computed once in the constructor."""

    model: GMRModel
    inputs: tuple[tuple[str, tuple[int]], ...]  # (group, expected shape), in spec order
    outputs: tuple[tuple[str, tuple[int]], ...]
    keys: tuple[tuple[str, str, str, str], ...]  # details keys per modality, preformatted
    d_max: list[list[float]]  # thresholds D_max^k per component and modality
    modality_groups: tuple[frozenset[str], ...]  # each modality's output groups
    slices: tuple[slice, ...]  # where each modality sits in the output vector
    # Output groups that have a second reading, with where each sits in the output vector, and
    # the modalities judged on both readings (all of whose groups have one), with their keys.
    second_slices: tuple[tuple[str, slice], ...]
    second_modalities: tuple[tuple[int, str, str], ...]


MISSING_POLICIES = ("error", "abstain")


@dataclass
class _ContextState:
    """One skill execution's context judgement (:meth:`GMRExpert._track_context`).

    Attributes:
        start: The context modalities' readings on the first judged tick, by modality index.
        anomalous: The start context is a taught anomaly's: every modality votes as always.
        withheld: Modalities kept out of the vote; parts: their unfamiliar parts.
        resting: This tick's familiar context modalities whose reading is the start's: out
            of range, they do not vote (within it, they count as always).
    """

    start: dict[int, np.ndarray] | None = None
    anomalous: bool = False
    withheld: frozenset[int] = frozenset()
    parts: tuple[Unfamiliarity, ...] = ()
    resting: frozenset[int] = frozenset()


def out_of_range(model: GMRModel, res, judged: Sequence[bool] | None = None) -> list[int]:
    """The modalities (indices) whose distance on this step exceeds its threshold
    (epsilon > 1), among the judged ones (all when ``judged`` is None)."""
    d_max = model.d_max_[res.k]
    return [
        i
        for i, (d_m, dmax) in enumerate(zip(res.d_m, d_max, strict=True))
        if (judged is None or judged[i]) and d_m > dmax
    ]


class GMRExpert:
    """Per-skill GMR anomaly expert.

    Args:
        models: Fitted :class:`GMRModel` per skill id.
        alpha: The paper's confidence scale alpha >= 0 (eq. 5).
        name: Expert name reported in decisions.
        missing: What a tick without one of the model's feature groups means. ``"error"``
            (default): a ValueError naming the missing and the given groups, since a misspelt
            key would otherwise switch the expert off without a word. ``"abstain"``: confidence
            0, for executors whose ticks may legitimately lack features (e.g. a sensor that
            reports at a lower rate).
        alpha_normal: The scale of a normal verdict's confidence (epsilon <= 1), >= 0; None
            (default): ``alpha`` on both sides, the paper's eq. 5.
        contexts: The taught anomalies' start contexts; given (even empty), the expert judges
            each execution's start context (the module docstring). None (default): no
            competence judgement, the paper's expert exactly.
        units: Unit of each feature group (``{"held_weight": "N"}``), for the unfamiliar
            parts' amounts; a group without one is reported in ``"SI"``.

    A skill without a model is unknown to the expert (``reset`` raises ValueError); that is the
    caller's choice of experts, not a missing feature.
    """

    def __init__(
        self,
        models: Mapping[str, GMRModel],
        alpha: float,
        name: str = "gmr",
        missing: str = "error",
        alpha_normal: float | None = None,
        contexts: TaughtContexts | None = None,
        units: Mapping[str, str] | None = None,
    ) -> None:
        for label, value in (("alpha", alpha), ("alpha_normal", alpha_normal)):
            if value is not None and (not value >= 0.0 or not math.isfinite(value)):
                raise ValueError(f"{label} must be a finite number >= 0, got {value}")
        if missing not in MISSING_POLICIES:
            raise ValueError(f"missing must be one of {list(MISSING_POLICIES)}, got {missing!r}")
        for skill, model in models.items():
            _check_thresholds(skill, model)
        self.models = dict(models)
        self.alpha = float(alpha)
        self.alpha_normal = None if alpha_normal is None else float(alpha_normal)
        self.name = name
        # The sensor whose failure silences it (detectors.monitor): its force and weight
        # modalities come from the wrist; the pose from the arm's joints, which it trusts.
        self.sensors = ("wrist",)
        self.missing = missing
        self.provenance: dict = {}  # filled by detectors.io.load_gmr_expert
        self.contexts = contexts
        self.units = dict(units or {})
        self._plan = {s: self._make_plan(m) for s, m in self.models.items()}
        self._context = _ContextState()  # this execution's context judgement
        # The force read a second time, from the arm's joint torques (detectors.second_reading):
        # None (default) judges the wrist alone; the monitor sets it where its bias check is on.
        self.second_force: ArmForceReading | None = None

    @staticmethod
    def _make_plan(model: GMRModel) -> _Plan:
        # Shapes and details keys are built here so that step() does no string formatting and
        # compares each group's shape against a ready tuple.
        ins = tuple((g, (model.group_dims[g],)) for g in model.spec.inputs)
        outs = tuple((g, (model.group_dims[g],)) for g in model.spec.output_groups)
        keys = tuple(
            (f"{m}/D_M", f"{m}/D_max", f"{m}/epsilon", f"{m}/confidence") for m in model.modalities
        )
        groups = tuple(frozenset(model.spec.outputs[m]) for m in model.modalities)
        slices = tuple(model.modality_slices()[m] for m in model.modalities)
        offsets = np.cumsum([0] + [shape[0] for _, shape in outs])
        second_slices = tuple(
            (g, slice(int(offsets[j]), int(offsets[j + 1])))
            for j, (g, _) in enumerate(outs)
            if g in SECOND_GROUPS
        )
        if any(g in SECOND_GROUPS for g, _ in ins):
            # Conditioned on a wrist reading, the two readings' expectations would differ too.
            second_slices = ()
        second = tuple(
            (i, f"{m}/D_M_wrist", f"{m}/D_M_arm")
            for i, m in enumerate(model.modalities)
            if second_slices and groups[i] <= SECOND_GROUPS
        )
        return _Plan(
            model, ins, outs, keys, model.d_max_.tolist(), groups, slices, second_slices, second
        )

    @classmethod
    def fit(
        cls,
        demos: Mapping[str, Sequence[Mapping[str, np.ndarray]]],
        specs: Mapping[str, GMRSpec],
        alpha: float,
        seed: int = 0,
        name: str = "gmr",
        missing: str = "error",
    ) -> GMRExpert:
        """Fit one model per skill from its demonstrations.

        Args:
            demos: Per skill id, a list of episodes, each a mapping group -> (T, d) array.
            specs: Per skill id, the feature split and K.
            alpha: Confidence scale (eq. 5).
            seed: Seed of every skill's k-means initialisation.
            name: Expert name.
            missing: ``"error"`` or ``"abstain"`` on a missing feature group (see the class).
        """
        missing_skills = sorted(set(specs) - set(demos))
        if missing_skills:
            raise ValueError(f"no demonstrations for skills {missing_skills}; have {sorted(demos)}")
        models = {s: fit_gmr(demos[s], spec, seed=seed) for s, spec in specs.items()}
        return cls(models, alpha=alpha, name=name, missing=missing)

    def refit(
        self,
        executions: Mapping[str, Sequence[Mapping[str, np.ndarray]]],
        seed: int = 0,
        **spec_changes,
    ) -> GMRExpert:
        """This expert fitted again on executions of your own, each skill with its own spec.

        What an executor other than the one the models were trained on needs: the paper's
        thresholds (eq. 4's D_max, the largest training distance per component) admit only
        courses within the spread of the training executions, and another executor's course
        of the same task can lie a few millimetres outside it (``examples/``: the scripted
        executor's pour is 5.5 mm from the DMP executions' mean at progress 0.62, where their
        spread is 1.6 mm). The spec (inputs, outputs, K, regularisation, floor), alpha,
        alpha_normal, name and missing policy are kept, the data changes, and so may fields of
        the refitted skills' specs (``spec_changes``, e.g. ``min_threshold=2.5`` for
        executions cleaner than a person's demonstrations: a program's executions differ only
        by what the scene varies, and a training sample's distance under the covariance of N
        executions that differ by an offset cannot exceed about sqrt(N - 1)).

        Args:
            executions: Per skill id, a list of nominal executions, each a mapping feature
                group -> (T, d) array, the groups and units of :meth:`Monitor.expects`.
                Skills left out keep their model.
            seed: Seed of every refitted skill's k-means initialisation.

        Raises:
            ValueError: A skill the expert has no model for, or a spec field it lacks.
        """
        unknown = sorted(set(executions) - set(self.models))
        if unknown:
            raise ValueError(
                f"GMR expert {self.name!r}: no model for skills {unknown} to refit; it has "
                f"{sorted(self.models)}"
            )
        unknown = sorted(set(spec_changes) - {f.name for f in dataclasses.fields(GMRSpec)})
        if unknown:
            raise ValueError(f"GMRSpec has no fields {unknown}")
        models = dict(self.models)
        for skill, episodes in executions.items():
            spec = dataclasses.replace(self.models[skill].spec, **spec_changes)
            models[skill] = fit_gmr(episodes, spec, seed=seed)
        return GMRExpert(
            models,
            self.alpha,
            self.name,
            self.missing,
            self.alpha_normal,
            contexts=self.contexts,
            units=self.units,
        )

    @property
    def skills(self) -> tuple[str, ...]:
        return tuple(self.models)

    def _plan_for(self, skill: str) -> _Plan:
        plan = self._plan.get(skill)
        if plan is None:
            raise ValueError(
                f"GMR expert {self.name!r}: unknown skill {skill!r}; known skills: "
                f"{sorted(self._plan)}"
            )
        return plan

    def reset(self, skill: str) -> None:
        """Start monitoring an execution of ``skill``: its context is judged from its first
        tick."""
        self._plan_for(skill)
        self._context = _ContextState()
        if self.second_force is not None:
            self.second_force.reset()

    def step(self, obs: Observation) -> ExpertOutput:
        """Judge one tick from ``obs.features``.

        Returns:
            The expert's answer; an abstention (confidence 0) when a needed feature group is
            missing and the expert was built with ``missing="abstain"``.

        Raises:
            ValueError: Unknown skill; a needed feature group missing (``missing="error"``);
                a group of another shape than the model's ``group_dims`` or with NaN, inf or
                non-numbers; features so large that the distance, epsilon or confidence is not
                a finite number (never read as "normal").
        """
        plan = self._plan_for(obs.skill)
        model, ins, outs, keys, d_max, modality_groups, slices = plan[:7]
        judged = None  # every modality, on the course
        if obs.off_course:
            off = set(obs.off_course)
            if any(g in off for g, _ in ins):
                # Conditioned on a group off the course, the expectation itself is off it.
                return ExpertOutput.abstain()
            judged = [not (groups & off) for groups in modality_groups]
            if not any(judged):
                return ExpertOutput.abstain()
        feats = obs.features
        try:
            x_in = _gather(feats, ins)
            x_out = _gather(feats, outs)
        except ValueError as err:
            raise ValueError(f"GMR expert {self.name!r}, skill {obs.skill!r}: {err}") from None
        if x_in is None or x_out is None:
            return self._without(obs, ins + outs)
        res = model.step(x_in, x_out)
        k = res.k
        details: dict[str, float] = {"k": float(k)}
        if self.second_force is not None and plan.second_modalities:
            res = self._both_readings(plan, feats, x_in, x_out, res, details)
        if self.contexts is not None:
            self._track_context(obs, model, slices, x_in, x_out, res, judged)
        withheld, unfamiliar = self._context.withheld, self._context.parts
        resting = self._context.resting
        if withheld:
            judged = [
                (judged is None or judged[i]) and i not in withheld
                for i in range(len(model.modalities))
            ]
            if not any(judged):
                return ExpertOutput(False, 0.0, {"abstained": 1.0}, unfamiliar)
        alpha, alpha_normal = self.alpha, self.alpha_normal
        anomaly, best_any, best_anom = False, 0.0, 0.0
        for i, ((k_dm, k_dmax, k_eps, k_c), d_m, dmax) in enumerate(
            zip(keys, res.d_m, d_max[k], strict=True)
        ):
            if judged is not None and not judged[i]:
                # Off the course by design: the distance is kept for the log, not judged
                # (no epsilon, no confidence, no vote).
                details[k_dm], details[k_dmax] = d_m, dmax
                continue
            eps = d_m / dmax
            p, c = gmr_confidence(eps, alpha, alpha_normal)
            # Also False for NaN: a NaN distance must never pass as "within the threshold".
            if not (0.0 <= eps < math.inf and 0.0 <= c <= 1.0):
                self._refuse_non_finite(obs, k_dm.split("/")[0], d_m, eps, c, x_in, x_out)
            details[k_dm], details[k_dmax], details[k_eps], details[k_c] = d_m, dmax, eps, c
            if p and i in resting:
                continue  # a context reading accepted at the start, unchanged: no vote
            best_any = c if c > best_any else best_any
            if p:
                anomaly = True
                best_anom = c if c > best_anom else best_anom
        return ExpertOutput(
            anomaly=anomaly,
            confidence=best_anom if anomaly else best_any,
            details=details,
            unfamiliar=unfamiliar,
        )

    def _both_readings(
        self,
        plan: _Plan,
        feats: Mapping[str, object],
        x_in: np.ndarray,
        x_out: np.ndarray,
        res: GMRStep,
        details: dict[str, float],
    ) -> GMRStep:
        """``res`` with each force modality's distance the smaller of the wrist's and the arm
        estimate's (two out of two: :mod:`detectors.second_reading`); both kept in
        ``details``. Unchanged on a tick without the arm's reading."""
        second = self.second_force.groups(feats)
        if second is None:
            return res
        x_arm = x_out.copy()
        for group, where in plan.second_slices:
            if group in second:
                x_arm[where] = second[group]
        arm = plan.model.step(x_in, x_arm)
        d_m = list(res.d_m)
        for i, k_wrist, k_arm in plan.second_modalities:
            details[k_wrist], details[k_arm] = d_m[i], arm.d_m[i]
            if arm.d_m[i] < d_m[i]:  # False for NaN: the wrist's stands
                d_m[i] = arm.d_m[i]
        return GMRStep(d_m=d_m, k=res.k)

    def _track_context(
        self,
        obs: Observation,
        model: GMRModel,
        slices: tuple[slice, ...],
        x_in: np.ndarray,
        x_out: np.ndarray,
        res,
        judged: list[bool] | None,
    ) -> None:
        """Judge the execution's context on its first judged tick: a context modality out of
        range there makes it unfamiliar (every modality out of range then is withheld with
        it), unless it is a taught anomaly's. A familiar context modality whose reading has not
        changed since then rests (:attr:`_ContextState.resting`): the held weight is one
        reading, accepted at the start, and its taught range moving with progress does not
        make it anomalous later."""
        state = self._context
        context = self.contexts.modalities.get(obs.skill, ())
        if not context:
            return
        readings = {i: x_out[slices[i]] for i, m in enumerate(model.modalities) if m in context}
        if state.start is not None:
            if not state.anomalous:
                state.resting = frozenset(
                    i
                    for i, r in readings.items()
                    if i not in state.withheld and np.array_equal(r, state.start[i])
                )
            return
        state.start = {i: r.copy() for i, r in readings.items()}  # x_out may be the caller's
        out = out_of_range(model, res, judged)
        new_context = [i for i in out if i in readings]
        if not new_context:
            return
        spec = model.spec
        groups = [g for i in new_context for g in spec.outputs[model.modalities[i]]]
        values = {g: np.asarray(obs.features[g], float).reshape(-1) for g in groups}
        if self.contexts.match(obs.skill, values, spec.noise) is not None:
            state.anomalous = True  # a taught anomaly's context: judged as always
            return
        # Every modality out of range goes with the context (a heavier bottle pulls the force
        # off its course too).
        mean = model.condition(x_in)[0][0]
        state.withheld = frozenset(out)
        state.parts = tuple(self._unfamiliar_part(model, slices, x_out, mean, res, i) for i in out)

    def _unfamiliar_part(
        self,
        model: GMRModel,
        slices: tuple[slice, ...],
        x_out: np.ndarray,
        mean: np.ndarray,
        res,
        i: int,
    ) -> Unfamiliarity:
        """Modality ``i``, out of its range, as a withheld unfamiliar part with how far beyond
        its threshold it lies from the expected output ``mean``."""
        name = model.modalities[i]
        members = model.spec.outputs[name]
        units = {self.units.get(g, "SI") for g in members}
        eps = res.d_m[i] / float(model.d_max_[res.k][i])
        return Unfamiliarity(
            expert=self.name,
            part=f"{name} ({', '.join(members)})",
            amount=beyond_threshold(x_out[slices[i]], mean[slices[i]], eps),
            unit=units.pop() if len(units) == 1 else "SI",
            withheld=True,
        )

    def _without(
        self, obs: Observation, groups: tuple[tuple[str, tuple[int]], ...]
    ) -> ExpertOutput:
        """A tick lacking some of the model's feature groups: abstain or raise, as configured."""
        if self.missing == "abstain":
            return ExpertOutput.abstain()
        absent = [g for g, _ in groups if obs.features.get(g) is None]
        raise ValueError(
            f"GMR expert {self.name!r}, skill {obs.skill!r}: feature groups {absent} missing; "
            f"the observation has {sorted(obs.features)}, the model needs "
            f"{[g for g, _ in groups]}. Check the keys' spelling, or build the expert with "
            "missing='abstain' if ticks without these features are expected"
        )

    def _refuse_non_finite(
        self,
        obs: Observation,
        modality: str,
        d_m: float,
        eps: float,
        c: float,
        x_in: np.ndarray,
        x_out: np.ndarray,
    ) -> None:
        largest = float(max(np.abs(x_in).max(), np.abs(x_out).max()))
        raise ValueError(
            f"GMR expert {self.name!r}, skill {obs.skill!r}: modality {modality!r} gave a "
            f"non-finite result (D_M = {d_m}, epsilon = {eps}, confidence = {c}); the largest "
            f"feature magnitude is {largest:.3g}, too large for the model's float64 "
            "arithmetic. Expected finite features of physical size (SI units: m, rad, N)"
        )


def _check_thresholds(skill: str, model: GMRModel) -> None:
    """Every ``D_max^k`` must be a finite positive number (epsilon divides by it)."""
    if model.d_max_ is None:
        raise ValueError(f"GMR model of skill {skill!r} has no thresholds: calibrate it")
    d_max = np.asarray(model.d_max_)
    if not (np.isfinite(d_max).all() and (d_max > 0).all()):
        raise ValueError(
            f"GMR model of skill {skill!r}: thresholds D_max must be finite and > 0, got "
            f"{d_max.tolist()}; refit or recalibrate the model"
        )


def _gather(
    feats: Mapping[str, np.ndarray], groups: tuple[tuple[str, tuple[int]], ...]
) -> np.ndarray | None:
    """Concatenate feature groups, checking each group's shape, dtype and finiteness.

    Returns:
        The float64 vector, or None if a group is missing from ``feats``.

    Raises:
        ValueError: A group of another shape than expected, non-numeric, or with NaN/inf.
    """
    parts = []
    for g, shape in groups:
        a = feats.get(g)
        if a is None:
            return None
        # Fast path: an ndarray of the right shape and a real number dtype (the common case).
        if type(a) is not np.ndarray or a.shape != shape or a.dtype.kind not in "fiu":
            a = _checked_group(g, a, shape)
        parts.append(a)
    x = np.concatenate(parts) if len(parts) > 1 else parts[0]
    if not np.isfinite(x).all():
        bad = next(g for (g, _), a in zip(groups, parts, strict=True) if not np.isfinite(a).all())
        raise ValueError(f"feature group {bad!r} contains NaN, inf or non-numbers: {feats[bad]}")
    return x if x.dtype == np.float64 else x.astype(float)


def _checked_group(g: str, value: object, shape: tuple[int]) -> np.ndarray:
    """Slow path of :func:`_gather`: convert an array-like group and say what is wrong with it."""
    try:
        a = np.asarray(value)
    except (ValueError, TypeError) as exc:  # e.g. a ragged list
        raise ValueError(f"feature group {g!r} is not an array of numbers ({exc})") from None
    if a.dtype.kind not in "fiu":
        raise ValueError(
            f"feature group {g!r} contains NaN, inf or non-numbers: dtype {a.dtype} ({a}); "
            "expected real numbers"
        )
    if a.shape != shape:
        raise ValueError(
            f"feature group {g!r}: expected shape {shape}, got {a.shape} (the skill's GMR model "
            f"was fitted on {shape[0]} values in this group)"
        )
    return a
