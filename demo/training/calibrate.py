"""The experts' confidences calibrated on the VLM's held-out episodes, and the log's summaries.

The VLM's training holds out whole episodes for validation (``report["val_episodes"]``). On
their monitor ticks the GMR's alpha (eq. 5) is fitted; on their frames the VLM expert's
confidence (eqs. 6-7) is measured against whether its verdict is right. The temperature of
the VLM's network is fitted by :func:`detectors.train_vlm` itself.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from demo.config.task import TaskDefinition
from detectors import GMRExpert
from detectors.calibration import familiarity_weight, fit_gmr_alpha, gmr_confidence_of, reliability
from detectors.contracts import ExpertOutput
from detectors.vlm import verdict_probability, vlm_decision
from skills.library import expected_state_tables

# The GMR's alpha before calibration (and with ``--no-vlm``, which collects no held-out ticks).
DEFAULT_ALPHA = 2.0


def gmr_margin(output: ExpertOutput, modalities: Sequence[str]) -> float:
    """``|epsilon - 1|`` of the modality that set the GMR's confidence (eq. 5 is monotone in
    it): the largest excess among anomalous modalities, else the smallest epsilon's gap."""
    eps = [output.details[f"{m}/epsilon"] for m in modalities]
    if output.anomaly:
        return max(e - 1.0 for e in eps if e > 1.0)
    return 1.0 - max(eps)


def held_out_calibration(
    model, report: dict, task: TaskDefinition, gmr: GMRExpert, episodes: list[dict]
) -> dict:
    """The calibration record of both experts on the episodes the VLM's training held out
    (``calibration.json``): the VLM network's temperature fit (from ``report``), the GMR's
    alpha fit (set on ``gmr`` where it helps, :func:`_calibrate_gmr`) and the VLM expert's
    reliability (:func:`_vlm_expert_reliability`).

    Args:
        model: The trained VLM (:class:`detectors.vlm_model.VLMModel`).
        report: :func:`detectors.train_vlm`'s report.
        task: The task trained.
        gmr: The GMR expert; its ``alpha`` and ``alpha_normal`` are set.
        episodes: The dataset's labelled episodes, in dataset order.
    """
    val_episodes = set(report["val_episodes"])
    held_out = [e for i, e in enumerate(episodes) if i in val_episodes]
    return {
        "vlm": report.get("calibration"),
        "gmr": _calibrate_gmr(gmr, [e["gmr"] for e in held_out]),
        "vlm_expert": _vlm_expert_reliability(model, task, held_out),
    }


def _calibrate_gmr(gmr: GMRExpert, rows: list[np.ndarray], before: float = DEFAULT_ALPHA) -> dict:
    """Fit the GMR's alpha on held-out ticks (the VLM's validation episodes) by the NLL of
    "the verdict is right", and set it on ``gmr`` only if it lowers their ECE (else ``before``
    stays); report both ECEs.

    Why the guard: eq. 5 maps the margin ``|epsilon - 1|`` monotonically to [0.5, 1), and the
    GMR's verdicts are not monotonically more often right with it (pouring's largest margins
    were right 63 % of the time). The NLL's alpha then trades one bin against another, and it
    can do so for the worse: on pouring's validation ticks a fitted 0.61 raised the ECE from
    0.156 to 0.207 and, applied, made the VLM win eq. 8's vote nearly always: nominal test
    pours stopped 17 of 20 times against 2 of 11 with alpha 2 (README, Generalisation).
    """
    data = np.concatenate(rows) if rows else np.zeros((0, 3))
    margin, verdict, truth = data[:, 0], data[:, 1] > 0.5, data[:, 2] > 0.5
    correct = verdict == truth
    fitted = fit_gmr_alpha(margin, correct)
    rel_before = reliability(gmr_confidence_of(margin, before), correct)
    rel_fitted = reliability(gmr_confidence_of(margin, fitted), correct)
    applied = rel_fitted["ece"] < rel_before["ece"]
    alpha = fitted if applied else before
    rel_alpha = rel_fitted if applied else rel_before
    # Then the normal side's own scale (eq. 5's alpha_n), by the NLL of the normal verdicts
    # alone, kept by the same guard: one alpha cannot fit both sides when the alarms' margins
    # are ten times the normal ones, and a normal verdict's confidence is capped at
    # sigma(-alpha) (0.88 at 2) however often it is right.
    normal = ~verdict
    normal_fitted = fit_gmr_alpha(margin[normal], correct[normal]) if normal.any() else alpha
    rel_normal = reliability(
        np.where(
            verdict, gmr_confidence_of(margin, alpha), gmr_confidence_of(margin, normal_fitted)
        ),
        correct,
    )
    normal_applied = bool(normal.any()) and rel_normal["ece"] < rel_alpha["ece"]
    gmr.alpha = float(alpha)
    gmr.alpha_normal = float(normal_fitted) if normal_applied else None
    ece_after = (rel_normal if normal_applied else rel_alpha)["ece"]
    return {
        "alpha": float(alpha),
        "alpha_before": float(before),
        "alpha_fitted": float(fitted),
        "applied": bool(applied),
        "alpha_normal": gmr.alpha_normal,
        "alpha_normal_fitted": float(normal_fitted),
        "alpha_normal_applied": normal_applied,
        "ece_alpha_normal_fitted": float(rel_normal["ece"]),
        "ticks": int(len(margin)),
        "verdicts_right": float(correct.mean()) if len(correct) else float("nan"),
        "ece_before": float(rel_before["ece"]),
        "ece_after": float(ece_after),  # the settings applied
        "ece_fitted": float(rel_fitted["ece"]),
        "reliability_before": rel_before,
        "reliability_after": rel_fitted,  # the fitted alpha's, applied or not
        "reliability_alpha_normal": rel_normal,  # with the normal side's fitted alpha
    }


def _vlm_expert_reliability(model, task: TaskDefinition, episodes: list[dict]) -> dict:
    """The VLM *expert's* confidence (eqs. 6-7 on g(s)) against whether its verdict is right
    (the frame's label outside g(s) = anomaly), on held-out frames: with the temperature, and
    with the temperature and the OOD weight; and the verdict's probability
    (:func:`detectors.vlm.verdict_probability`: eq. 6 without its ``1/|g|``), which is what
    a calibrated expert's confidence would be."""
    tables = expected_state_tables(task.skills)
    frames = np.concatenate([e["frames"] for e in episodes]) if episodes else None
    if frames is None or not len(frames):
        return {}
    texts = [t for e in episodes for t in e["texts"]]
    skills = [k for e in episodes for k in e["skills"]]
    progress = np.concatenate([e["progress"] for e in episodes])
    labels = np.concatenate([e["labels"] for e in episodes])
    probs = model.predict_proba_batch(frames, texts)
    ood = model.ood_ratio_batch(frames, texts)
    # The expert's weight (detectors.vlm) reads the skill execution's frames so far: one
    # execution per episode and skill, frames in order.
    execution = [(n, k) for n, e in enumerate(episodes) for k in e["skills"]]
    conf, conf_ood, verdict_p, in_transition, correct = [], [], [], [], []
    seen: dict[tuple, list[float]] = {}
    for p, k, s, y, r, x in zip(probs, skills, progress, labels, ood, execution, strict=True):
        expected = tables[k](float(s))
        anomaly, c = vlm_decision(p, expected, model.class_names)
        conf.append(c)
        verdict_p.append(verdict_probability(p, expected, model.class_names))
        in_transition.append(len(expected) > 1)
        if np.isnan(r):
            conf_ood.append(c)
        else:
            seen.setdefault(x, []).append(float(r))
            conf_ood.append(c * familiarity_weight(seen[x], model.ood_band))
        correct.append(anomaly == (model.class_names[int(y)] not in expected))
    rel = reliability(np.asarray(conf), np.asarray(correct))
    rel_ood = reliability(np.asarray(conf_ood), np.asarray(correct))
    rel_verdict = reliability(np.asarray(verdict_p), np.asarray(correct))
    return {
        "frames": int(len(conf)),
        "ece": rel["ece"],
        "reliability": rel,
        "ece_with_ood": rel_ood["ece"],
        "reliability_with_ood": rel_ood,
        "ece_verdict_probability": rel_verdict["ece"],
        "reliability_verdict_probability": rel_verdict,
        "transition_frames": int(sum(in_transition)),  # |g| = 2: eq. 6 halves C there
    }


def threshold_summary(reports: Mapping[str, Mapping]) -> str:
    """One line on the GMR's thresholds: how many the paper's rule (the training maximum) set
    and how many the floor (``min_threshold``) raised."""
    total = floored = 0
    parts = []
    for skill, report in reports.items():
        for name, mod in report["modalities"].items():
            total += report["components"]
            floored += mod["set_by_floor"]
            parts.append(f"{skill}/{name} max {mod['training_max'][2]:.2f}")
    return (
        f"GMR thresholds: {total - floored} of {total} the training maximum (paper), "
        f"{floored} raised to the floor; " + ", ".join(parts)
    )


def gmr_calibration_summary(calibration: Mapping) -> str:
    """What :func:`_calibrate_gmr` decided, in one phrase."""
    c = calibration
    text = (
        f"alpha {c['alpha_fitted']:.2f} fitted, held-out ECE {c['ece_before']:.3f} -> "
        f"{c['ece_fitted']:.3f}: "
        + ("applied" if c["applied"] else f"not applied, alpha {c['alpha_before']:g} kept")
    )
    if "alpha_normal_fitted" in c:  # a calibration of one alpha for both sides has none
        text += (
            f"; the normal side's alpha {c['alpha_normal_fitted']:.2f} fitted, ECE -> "
            f"{c['ece_alpha_normal_fitted']:.3f}: "
            + ("applied" if c["alpha_normal_applied"] else "not applied")
        )
    return text
