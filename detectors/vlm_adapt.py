"""Adapting the VLM to a new setup from a few nominal executions' frames.

A nominal execution of a new object (a glass of another shape, a bottle of another colour) is
labelled by progress, as the task's expected states say it must look: a frame at progress
``s`` whose g(s) holds one class is that class; a frame in a transition interval (two classes)
is left out, as its truth is ambiguous without the simulator. The network's weights are then
fine-tuned on those frames for a few steps, held near the trained weights by an L2 penalty on
their change (``anchor``, L2-SP): the new frames hold no anomalies, and a free fine-tune on
them alone would teach the network to call every frame nominal.

:func:`needs_adaptation` decides whether to fine-tune at all: only when the trained network
calls some of the new setup's nominal frames anomalous with confidence (eq. 7's C after the
familiarity weight above :data:`CONFIDENT`); a VLM that already reads the new setup right is
left as it is.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from detectors.calibration import familiarity_weight
from detectors.vlm import ExpectedStates, vlm_decision
from detectors.vlm_model import VLMModel

CONFIDENT = 0.5  # a frame's eq. 7 confidence above this is a verdict the fusion may follow


@dataclass(frozen=True)
class RecordedFrames:
    """Frames of nominal executions of a new setup, each with what the VLM is told.

    Attributes:
        frames: uint8 RGB ``(N, H, W, 3)``.
        texts: The skill's description at each frame.
        skills: The skill id at each frame.
        progress: The skill's progress at each frame, in [0, 1].
    """

    frames: np.ndarray
    texts: Sequence[str]
    skills: Sequence[str]
    progress: np.ndarray


@dataclass(frozen=True)
class VLMAdaptConfig:
    """Fine-tuning settings.

    Attributes:
        steps: Optimisation steps (batches).
        batch_size: Frames per step.
        lr: AdamW learning rate.
        anchor: Weight of ``sum (theta - theta_0)^2`` (L2-SP), per parameter element.
        seed: Seed of the batch order.
    """

    steps: int = 60
    batch_size: int = 32
    lr: float = 3e-4
    anchor: float = 10.0
    seed: int = 0


def progress_labels(
    skills: Sequence[str],
    progress: np.ndarray,
    expected: Mapping[str, ExpectedStates],
    class_names: Sequence[str],
) -> np.ndarray:
    """Per frame its class index where g(progress) holds one class, else -1 (left out)."""
    out = np.full(len(skills), -1, dtype=np.int64)
    for i, (skill, s) in enumerate(zip(skills, progress, strict=True)):
        table = expected.get(skill)
        if table is None:
            continue
        classes = table(float(min(max(s, 0.0), 1.0)))
        if len(classes) == 1:
            out[i] = list(class_names).index(next(iter(classes)))
    return out


def confident_false_alarms(
    model: VLMModel,
    frames: np.ndarray,
    texts: Sequence[str],
    skills: Sequence[str],
    progress: np.ndarray,
    expected: Mapping[str, ExpectedStates],
) -> float:
    """The share of nominal frames the VLM calls anomalous with confidence above
    :data:`CONFIDENT`, after its familiarity weight (each frame judged as its execution's
    first, so the weight is the frame's own)."""
    if len(frames) == 0:
        return 0.0
    confident = 0
    for i in range(len(frames)):
        probs, ood = model.predict(frames[i], texts[i])
        g = expected[skills[i]](float(min(max(progress[i], 0.0), 1.0)))
        anomaly, conf = vlm_decision(probs, g, model.class_names)
        weight = 1.0 if np.isnan(ood) else familiarity_weight([float(ood)], model.ood_band)
        confident += bool(anomaly and conf * weight > CONFIDENT)
    return confident / len(frames)


def needs_adaptation(share_false: float) -> bool:
    """Fine-tune when any nominal frame was read anomalous with confidence."""
    return share_false > 0.0


def finetune_vlm(
    model: VLMModel,
    frames: np.ndarray,
    texts: Sequence[str],
    labels: np.ndarray,
    config: VLMAdaptConfig | None = None,
) -> tuple[VLMModel, dict]:
    """A copy of ``model`` fine-tuned on labelled frames (labels -1 are left out); its
    normalisation, temperature and densities are kept.

    Returns:
        ``(model, report)``: the report holds the frames used (``frames_used``), the steps
        and the last loss.
    """
    cfg = config or VLMAdaptConfig()
    keep = np.flatnonzero(np.asarray(labels) >= 0)
    if len(keep) == 0:
        raise ValueError("no frame with a single expected class to fine-tune on")
    net = copy.deepcopy(model.net)
    anchor = [p.detach().clone() for p in net.parameters()]
    x_all = model.to_tensor(np.asarray(frames)[keep])
    t_all = model.tokens([texts[i] for i in keep])
    y_all = torch.from_numpy(np.asarray(labels)[keep].astype(np.int64))
    gen = torch.Generator().manual_seed(cfg.seed)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=0.0)
    net.train()
    loss_value = float("nan")
    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed)
        for _ in range(cfg.steps):
            idx = torch.randint(len(keep), (min(cfg.batch_size, len(keep)),), generator=gen)
            logits = net(x_all[idx], t_all[idx])
            params = zip(net.parameters(), anchor, strict=True)
            drift = sum(((p - p0) ** 2).sum() for p, p0 in params)
            loss = F.cross_entropy(logits, y_all[idx]) + cfg.anchor * drift
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_value = float(loss.detach())
    net.eval()
    blob = model.to_blob()
    blob["state_dict"] = net.state_dict()
    adapted = VLMModel.from_blob(blob)
    report = {"frames_used": int(len(keep)), "steps": cfg.steps, "last_loss": loss_value}
    return adapted, report


def adapt_vlm_model(
    model: VLMModel,
    recorded: RecordedFrames,
    expected: Mapping[str, ExpectedStates],
    seed: int = 0,
) -> tuple[VLMModel, dict]:
    """The VLM fine-tuned on ``recorded`` frames labelled by progress when it reads some of
    them anomalous with confidence (:func:`needs_adaptation`), else ``model`` itself.

    Returns:
        ``(model, entry)``: what was done, with the confident false-alarm share of the frames
        before and (when fine-tuned) after, and the fine-tune's report.
    """
    r = recorded
    before = confident_false_alarms(model, r.frames, r.texts, r.skills, r.progress, expected)
    entry = {"frames": len(r.frames), "confident_false_alarms_before": before}
    if not needs_adaptation(before):
        return model, entry | {"fine_tuned": False}
    labels = progress_labels(r.skills, r.progress, expected, model.class_names)
    tuned, report = finetune_vlm(model, r.frames, r.texts, labels, VLMAdaptConfig(seed=seed))
    after = confident_false_alarms(tuned, r.frames, r.texts, r.skills, r.progress, expected)
    tuned.provenance["adaptation"] = report
    return tuned, entry | {"fine_tuned": True, "confident_false_alarms_after": after} | report
