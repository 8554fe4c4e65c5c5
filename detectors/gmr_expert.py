"""The GMR expert: thresholded Mahalanobis distances turned into P and C (paper eqs. 3-5).

Per output modality ``m`` (e.g. force, relative distance)::

    epsilon_m = D_M,m / D_max,m^k,   k = argmax_k P(k | xi_I)
    P_m = anomaly  iff  epsilon_m > 1                                         (eq. 4)
    C_m = sigma(-alpha (epsilon_m - 1))  if epsilon_m > 1
          sigma( alpha (epsilon_m - 1))  otherwise,   sigma(x) = 1 / (1 + e^x)  (eq. 5)

Note the paper's sigma has ``+x`` in the exponent, so C is 0.5 at the threshold and grows
towards 1 the farther epsilon is from it, on either side. The expert reports an anomaly if any
modality does; C is the highest C among anomalous modalities, or the highest overall when none is
anomalous.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from detectors.contracts import ExpertOutput, Observation
from detectors.gmr import GMRModel, GMRSpec, fit_gmr


def paper_sigma(x: float) -> float:
    """The paper's sigmoid, ``1 / (1 + e^x)`` (note the sign), computed without overflow."""
    if x >= 0.0:
        ex = math.exp(-x)
        return ex / (1.0 + ex)
    return 1.0 / (1.0 + math.exp(x))


def gmr_confidence(epsilon: float, alpha: float) -> tuple[bool, float]:
    """Eqs. 4-5 for one modality.

    Args:
        epsilon: ``D_M / D_max^k`` (dimensionless, >= 0).
        alpha: Confidence scale, >= 0.

    Returns:
        ``(P, C)``: anomaly iff ``epsilon > 1``; C in [0.5, 1).
    """
    if epsilon > 1.0:
        return True, paper_sigma(-alpha * (epsilon - 1.0))
    return False, paper_sigma(alpha * (epsilon - 1.0))


class GMRExpert:
    """Per-skill GMR anomaly expert.

    Args:
        models: Fitted :class:`GMRModel` per skill id.
        alpha: The paper's confidence scale alpha >= 0 (eq. 5).
        name: Expert name reported in decisions.
    """

    def __init__(self, models: Mapping[str, GMRModel], alpha: float, name: str = "gmr") -> None:
        if not alpha >= 0.0 or not math.isfinite(alpha):
            raise ValueError(f"alpha must be a finite number >= 0, got {alpha}")
        for skill, model in models.items():
            if model.d_max_ is None:
                raise ValueError(f"GMR model of skill {skill!r} has no thresholds: calibrate it")
        self.models = dict(models)
        self.alpha = float(alpha)
        self.name = name
        self.provenance: dict = {}  # filled by detectors.io.load_gmr_expert
        # Per skill: (model, input groups with dims, output groups with dims, modality names,
        # details key names), so that step() does no string formatting.
        self._plan = {s: self._make_plan(m) for s, m in self.models.items()}

    @staticmethod
    def _make_plan(model: GMRModel) -> tuple:
        ins = tuple((g, model.group_dims[g]) for g in model.spec.inputs)
        outs = tuple((g, model.group_dims[g]) for g in model.spec.output_groups)
        keys = tuple(
            (f"{m}/D_M", f"{m}/D_max", f"{m}/epsilon", f"{m}/confidence") for m in model.modalities
        )
        return model, ins, outs, keys, model.d_max_.tolist()

    @classmethod
    def fit(
        cls,
        demos: Mapping[str, Sequence[Mapping[str, np.ndarray]]],
        specs: Mapping[str, GMRSpec],
        alpha: float,
        seed: int = 0,
        name: str = "gmr",
    ) -> GMRExpert:
        """Fit one model per skill from its demonstrations.

        Args:
            demos: Per skill id, a list of episodes, each a mapping group -> (T, d) array.
            specs: Per skill id, the feature split and K.
            alpha: Confidence scale (eq. 5).
            seed: Seed of every skill's k-means initialisation.
            name: Expert name.
        """
        missing = sorted(set(specs) - set(demos))
        if missing:
            raise ValueError(f"no demonstrations for skills {missing}; have {sorted(demos)}")
        models = {s: fit_gmr(demos[s], spec, seed=seed) for s, spec in specs.items()}
        return cls(models, alpha=alpha, name=name)

    @property
    def skills(self) -> tuple[str, ...]:
        return tuple(self.models)

    def _plan_for(self, skill: str) -> tuple:
        plan = self._plan.get(skill)
        if plan is None:
            raise ValueError(
                f"GMR expert {self.name!r}: unknown skill {skill!r}; known skills: "
                f"{sorted(self._plan)}"
            )
        return plan

    def reset(self, skill: str) -> None:
        """Start monitoring ``skill`` (the GMR expert is stateless; this checks the id)."""
        self._plan_for(skill)

    def step(self, obs: Observation) -> ExpertOutput:
        """Judge one tick from ``obs.features``.

        Returns:
            An abstention (confidence 0) when a needed feature group is missing this tick.

        Raises:
            ValueError: Unknown skill, or a feature group of the wrong shape or with NaN/inf.
        """
        model, ins, outs, keys, d_max = self._plan_for(obs.skill)
        feats = obs.features
        try:
            x_in = _gather(feats, ins)
            x_out = _gather(feats, outs)
        except KeyError:
            return ExpertOutput.abstain()
        res = model.step(x_in, x_out)
        k = res.k
        anomaly, best_any, best_anom = False, 0.0, 0.0
        details: dict[str, float] = {"k": float(k)}
        for (k_dm, k_dmax, k_eps, k_c), d_m, dmax in zip(keys, res.d_m, d_max[k], strict=True):
            eps = d_m / dmax
            p, c = gmr_confidence(eps, self.alpha)
            details[k_dm], details[k_dmax], details[k_eps], details[k_c] = d_m, dmax, eps, c
            best_any = c if c > best_any else best_any
            if p:
                anomaly = True
                best_anom = c if c > best_anom else best_anom
        return ExpertOutput(
            anomaly=anomaly, confidence=best_anom if anomaly else best_any, details=details
        )


def _gather(feats: Mapping[str, np.ndarray], groups: tuple[tuple[str, int], ...]) -> np.ndarray:
    """Concatenate feature groups, checking shape and finiteness (KeyError if one is missing)."""
    parts = [feats[g] for g, _ in groups]
    try:
        x = np.concatenate(parts) if len(parts) > 1 else np.asarray(parts[0], dtype=float)
        ok = x.ndim == 1 and x.shape[0] == sum(d for _, d in groups) and np.isfinite(x).all()
    except (ValueError, TypeError):
        ok = False
    if ok:
        return x if x.dtype == np.float64 else x.astype(float)
    # Slow path, only on bad input: find the offending group and name it.
    for (g, d), part in zip(groups, parts, strict=True):
        a = np.asarray(part)
        if a.shape != (d,):
            raise ValueError(f"feature group {g!r}: expected shape ({d},), got {a.shape}")
        if not np.issubdtype(a.dtype, np.number) or not np.isfinite(a).all():
            raise ValueError(f"feature group {g!r} contains NaN, inf or non-numbers: {a}")
    raise ValueError(f"feature groups {[g for g, _ in groups]} could not be combined")
