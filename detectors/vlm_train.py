"""Training the ConditionNET-style classifier on labelled frames.

Loss: cross-entropy over {pre, effect, unsatisfied}, plus an optional consistency term in the
spirit of ConditionNET's: within a batch, frames of the same episode that carry the same label
should receive the same class distribution (mean squared difference of their probabilities).
The held-out split is by episode, so neighbouring frames of one recording never sit on both
sides of it. Early stopping keeps the weights of the epoch with the lowest held-out loss.
Light augmentation (per-channel gain and offset, sub-frame shifts) keeps the model from
memorising pixels.

Determinism without global side effects: the whole run happens inside
``torch.random.fork_rng``, seeded from ``config.seed`` (initialisation, dropout), with a local
``torch.Generator`` for batch order and augmentation; the caller's RNG state and thread count are
restored afterwards.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from detectors.calibration import FeatureDensity, fit_temperature, reliability, softmax
from detectors.pixel_density import PixelDensity
from detectors.vlm_model import (
    CLASS_NAMES,
    PAD_ID,
    UNK_ID,
    ConditionNet,
    VLMModel,
    WordTokenizer,
    resize_frames,
)

WARMUP_FRACTION = 0.15  # of the epochs: the one-cycle schedule's rising learning rate


@dataclass(frozen=True)
class VLMTrainConfig:
    """Architecture and optimisation settings (defaults: the project's VLM expert).

    Attributes:
        img_size: Input side S in pixels (frames are resized to S x S with cv2.INTER_AREA).
        d_model, n_heads, state_layers, text_layers, cond_layers, dropout: Architecture.
        epochs: Upper bound on epochs.
        batch_size: Frames per optimisation step.
        lr: Peak AdamW learning rate (one-cycle schedule over ``epochs``).
        weight_decay: AdamW weight decay.
        val_fraction: Share of episodes held out for validation / early stopping.
        patience: Epochs without a better held-out loss before stopping, counted from the end
            of the learning rate's warm-up at the earliest.
        seed: Seed of the split, initialisation, batch order and augmentation.
        augment: Colour jitter and shifts on training batches.
        jitter: Max relative per-channel gain change; offsets are up to half of it.
        max_shift: Max shift as a fraction of the image side.
        consistency_weight: Weight of the same-episode, same-label consistency term.
        text_dropout: Probability that a training frame's description is replaced by unknown
            words (every token ``<unk>``, the padding kept): the VLM then also learns to judge
            a frame from the image alone, which is what it must do with a wording it cannot
            read (a user's own words map to ``<unk>``). Condition dropout, as classifier-free
            guidance trains its unconditional model. 0 draws nothing.
        num_threads: torch threads during training (None: leave as is).
        time_limit_s: Stop after this much wall time (None: no limit). A guard against a
            runaway, not a stopping rule: when it ends training, the weights depend on the
            machine's load, and the report's ``stopped_by`` says ``"time_limit"``.
        calibrate: After training, fit the temperature on the held-out frames and the
            feature density for the OOD score (:func:`calibrate_vlm`).
        pixel_density_components: With calibration, also fit a pixel-space density of this
            many principal components on the training frames
            (:class:`~detectors.pixel_density.PixelDensity`): a second OOD ratio, of the
            scene rather than of the features. 0: none.
        progress: Show a tqdm progress bar.
    """

    img_size: int = 64
    d_model: int = 48
    n_heads: int = 4
    state_layers: int = 1
    text_layers: int = 1
    cond_layers: int = 1
    dropout: float = 0.0
    epochs: int = 40
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-2
    val_fraction: float = 0.2
    patience: int = 6
    seed: int = 0
    augment: bool = True
    jitter: float = 0.15
    max_shift: float = 0.06
    consistency_weight: float = 0.1
    text_dropout: float = 0.0
    num_threads: int | None = None
    time_limit_s: float | None = None
    calibrate: bool = True
    pixel_density_components: int = 0
    progress: bool = True


def drop_text(tokens: torch.Tensor, p: float, gen: torch.Generator) -> torch.Tensor:
    """``tokens`` (B, L) with each row's words, with probability ``p``, replaced by ``<unk>``;
    the padding stays, so a dropped description keeps its length."""
    if p <= 0.0:
        return tokens
    dropped = torch.rand(tokens.shape[0], generator=gen) < p
    out = tokens.clone()
    out[dropped.unsqueeze(1) & (tokens != PAD_ID)] = UNK_ID
    return out


def split_by_episode(
    episode_ids: np.ndarray, val_fraction: float, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean train/val masks; whole episodes go to one side (at least one each if >= 2)."""
    eps = np.unique(episode_ids)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(eps)
    n_val = int(round(val_fraction * len(eps)))
    n_val = min(max(n_val, 1), len(eps) - 1) if len(eps) >= 2 and val_fraction > 0 else 0
    val = np.isin(episode_ids, perm[:n_val])
    return ~val, val


def _augment(x: torch.Tensor, cfg: VLMTrainConfig, gen: torch.Generator) -> torch.Tensor:
    """x: float (B, 3, S, S) in [0, 1] -> jittered and shifted copy."""
    b = x.shape[0]
    gain = 1.0 + cfg.jitter * (2 * torch.rand(b, 3, 1, 1, generator=gen) - 1)
    offset = 0.5 * cfg.jitter * (2 * torch.rand(b, 3, 1, 1, generator=gen) - 1)
    x = (x * gain + offset).clamp(0.0, 1.0)
    if cfg.max_shift > 0:
        theta = torch.zeros(b, 2, 3)
        theta[:, 0, 0] = theta[:, 1, 1] = 1.0
        theta[:, :, 2] = 2 * cfg.max_shift * (2 * torch.rand(b, 2, generator=gen) - 1)
        grid = F.affine_grid(theta, list(x.shape), align_corners=False)
        x = F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)
    return x


def _consistency(probs: torch.Tensor, ep: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    same = (ep[:, None] == ep[None, :]) & (y[:, None] == y[None, :])
    same.fill_diagonal_(False)
    if not same.any():
        return probs.new_zeros(())
    d2 = torch.cdist(probs, probs).pow(2)
    return (d2 * same).sum() / same.sum()


def train_vlm(
    frames: np.ndarray,
    descriptions: Sequence[str],
    labels: np.ndarray,
    episode_ids: np.ndarray,
    config: VLMTrainConfig | None = None,
    vocab_descriptions: Sequence[str] | None = None,
    class_names: Sequence[str] = CLASS_NAMES,
    provenance: Mapping | None = None,
) -> tuple[VLMModel, dict]:
    """Train the classifier.

    Args:
        frames: uint8 RGB frames, (N, H, W, 3).
        descriptions: The skill description of each frame, (N,).
        labels: Class index of each frame into ``class_names``, (N,).
        episode_ids: Episode of each frame, (N,); the split is by episode.
        config: Settings (defaults if None).
        vocab_descriptions: Texts the vocabulary is built from (e.g. every skill description
            in the task YAMLs); defaults to the distinct ``descriptions``.
        class_names: Output classes in label order.
        provenance: Recorded in the model (scenario, seed, dataset path, ...).

    Returns:
        ``(model, report)``; the report holds the split, the per-epoch history, the best epoch,
        held-out accuracy and confusion matrix (rows: truth, columns: prediction).
    """
    cfg = config or VLMTrainConfig()
    frames = np.asarray(frames)
    n = len(frames)
    labels = np.asarray(labels)
    episode_ids = np.asarray(episode_ids)
    if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be uint8 (N, H, W, 3), got {frames.dtype} {frames.shape}")
    if len(descriptions) != n or labels.shape != (n,) or episode_ids.shape != (n,):
        raise ValueError(
            f"need one description, label and episode id per frame: {n} frames, "
            f"{len(descriptions)} descriptions, labels {labels.shape}, episodes {episode_ids.shape}"
        )
    n_cls = len(class_names)
    if n and (labels.min() < 0 or labels.max() >= n_cls):
        raise ValueError(f"labels must be in [0, {n_cls}) for classes {list(class_names)}")

    t0 = time.perf_counter()
    small = resize_frames(frames, cfg.img_size)
    tok = WordTokenizer.build(vocab_descriptions or sorted(set(descriptions)))
    tr, va = split_by_episode(episode_ids, cfg.val_fraction, cfg.seed)
    mean = small[tr].reshape(-1, 3).mean(0) / 255.0
    std = np.maximum(small[tr].reshape(-1, 3).std(0) / 255.0, 1e-3)
    arch = {
        "vocab_size": len(tok.vocab),
        "max_text_len": tok.max_len,
        "n_classes": n_cls,
        "img_size": cfg.img_size,
        "d_model": cfg.d_model,
        "n_heads": cfg.n_heads,
        "state_layers": cfg.state_layers,
        "text_layers": cfg.text_layers,
        "cond_layers": cfg.cond_layers,
        "dropout": cfg.dropout,
    }
    images = torch.from_numpy(np.ascontiguousarray(small.transpose(0, 3, 1, 2)))  # uint8
    tokens = torch.tensor([tok.encode(d) for d in descriptions], dtype=torch.long)
    y_all = torch.from_numpy(labels.astype(np.int64))
    _, ep_codes = np.unique(episode_ids, return_inverse=True)
    ep_all = torch.from_numpy(ep_codes.astype(np.int64))
    mean_t = torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1)
    std_t = torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1)
    tr_idx = torch.from_numpy(np.flatnonzero(tr))
    va_idx = torch.from_numpy(np.flatnonzero(va))

    threads = torch.get_num_threads()
    history: list[dict] = []
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        if cfg.num_threads:
            torch.set_num_threads(cfg.num_threads)
        try:
            gen = torch.Generator().manual_seed(cfg.seed)
            net = ConditionNet(**arch)
            opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
            steps_per_epoch = max(1, -(-len(tr_idx) // cfg.batch_size))
            sched = torch.optim.lr_scheduler.OneCycleLR(
                opt,
                max_lr=cfg.lr,
                total_steps=cfg.epochs * steps_per_epoch,
                pct_start=WARMUP_FRACTION,
            )

            def evaluate(idx: torch.Tensor) -> tuple[float, float, np.ndarray]:
                net.eval()
                conf = np.zeros((n_cls, n_cls), dtype=np.int64)
                loss_sum = 0.0
                with torch.inference_mode():
                    for s in range(0, len(idx), 512):
                        b = idx[s : s + 512]
                        x = (images[b].float() / 255.0 - mean_t) / std_t
                        logits = net(x, tokens[b])
                        loss_sum += float(F.cross_entropy(logits, y_all[b], reduction="sum"))
                        np.add.at(conf, (y_all[b].numpy(), logits.argmax(1).numpy()), 1)
                return loss_sum / max(len(idx), 1), np.trace(conf) / max(len(idx), 1), conf

            best = (np.inf, -1, copy.deepcopy(net.state_dict()))
            warmup_epochs = math.ceil(WARMUP_FRACTION * cfg.epochs)
            bar = tqdm(range(cfg.epochs), desc="train VLM", disable=not cfg.progress)
            stopped_by = "epochs"
            for epoch in bar:
                net.train()
                perm = tr_idx[torch.randperm(len(tr_idx), generator=gen)]
                tot = 0.0
                for s in range(0, len(perm), cfg.batch_size):
                    b = perm[s : s + cfg.batch_size]
                    x = images[b].float() / 255.0
                    if cfg.augment:
                        x = _augment(x, cfg, gen)
                    text = drop_text(tokens[b], cfg.text_dropout, gen)
                    logits = net((x - mean_t) / std_t, text)
                    loss = F.cross_entropy(logits, y_all[b])
                    if cfg.consistency_weight > 0:
                        probs = logits.softmax(-1)
                        loss = loss + cfg.consistency_weight * _consistency(
                            probs, ep_all[b], y_all[b]
                        )
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    sched.step()
                    tot += float(loss.detach()) * len(b)
                row = {"epoch": epoch, "train_loss": tot / max(len(perm), 1)}
                if len(va_idx):
                    row["val_loss"], row["val_acc"], _ = evaluate(va_idx)
                    score = row["val_loss"]
                else:
                    score = row["train_loss"]
                history.append(row)
                bar.set_postfix({k: round(v, 4) for k, v in row.items() if k != "epoch"})
                if score < best[0]:
                    best = (score, epoch, copy.deepcopy(net.state_dict()))
                # Patience counts from the end of the one-cycle warm-up at the earliest: while
                # the learning rate rises the held-out loss is noisy, and a stop there kept
                # epoch-5 weights of a 10k-frame set (held-out accuracy 0.78).
                elif epoch - max(best[1], warmup_epochs) >= cfg.patience:
                    stopped_by = "early_stopping"
                    break
                if cfg.time_limit_s is not None and time.perf_counter() - t0 > cfg.time_limit_s:
                    stopped_by = "time_limit"
                    break
            bar.close()
            net.load_state_dict(best[2])
            val_loss, val_acc, conf = evaluate(va_idx) if len(va_idx) else (np.nan, np.nan, None)
        finally:
            torch.set_num_threads(threads)

    report = {
        "n_train": int(tr.sum()),
        "n_val": int(va.sum()),
        "val_episodes": sorted(np.unique(episode_ids[va]).tolist()),
        "best_epoch": int(best[1]),
        "epochs_run": len(history),
        "stopped_by": stopped_by,
        "val_loss": float(val_loss),
        "val_acc": float(val_acc),
        "val_confusion": None if conf is None else conf.tolist(),
        "history": history,
        "time_s": time.perf_counter() - t0,
        # What shaped the weights; the progress bar did not, so a quiet retrain writes the
        # same file.
        "config": {k: v for k, v in dataclasses.asdict(cfg).items() if k != "progress"},
    }
    summary = {k: report[k] for k in ("n_train", "n_val", "best_epoch", "val_acc", "val_loss")}
    model = VLMModel(
        net,
        tok,
        img_size=cfg.img_size,
        mean=mean,
        std=std,
        arch=arch,
        class_names=class_names,
        provenance={**dict(provenance or {}), "train": summary, "config": report["config"]},
    )
    if cfg.calibrate and len(va_idx) and len(tr_idx):
        calibration = calibrate_vlm(
            model,
            frames,
            descriptions,
            labels,
            tr,
            va,
            cfg.seed,
            pixel_components=cfg.pixel_density_components,
        )
        report["calibration"] = calibration
        model.provenance["calibration"] = {
            k: v for k, v in calibration.items() if not k.startswith("reliability")
        }
    return model, report


def calibrate_vlm(
    model: VLMModel,
    frames: np.ndarray,
    descriptions: Sequence[str],
    labels: np.ndarray,
    train_mask: np.ndarray,
    val_mask: np.ndarray,
    seed: int,
    max_density_frames: int = 20000,
    pixel_components: int = 0,
) -> dict:
    """Fit the model's temperature on the held-out frames and its feature density on the
    training frames (reference: the held-out frames), in place; report both. With
    ``pixel_components``, a pixel density (:class:`PixelDensity`) too, on the same frames.

    Returns:
        ``temperature``, the held-out ``ece_before`` / ``ece_after`` of the top-label
        probability, their reliability bins, and the OOD ``reference`` with the held-out
        frames' ratio quantiles.
    """
    texts = list(descriptions)
    val = np.flatnonzero(val_mask)
    train = np.flatnonzero(train_mask)
    if len(train) > max_density_frames:  # the density needs a few thousand frames, not all
        train = np.sort(np.random.default_rng(seed).choice(train, max_density_frames, False))
    val_frames, train_frames = frames[val], frames[train]  # gathered once: the densities' input
    h_val, z_val = model.hidden_and_logits_batch(val_frames, [texts[i] for i in val])
    h_tr, _ = model.hidden_and_logits_batch(train_frames, [texts[i] for i in train])
    y_val = np.asarray(labels)[val]
    before = softmax(z_val)
    temperature = fit_temperature(z_val, y_val)
    after = softmax(z_val, temperature)
    rel_before = reliability(before.max(1), before.argmax(1) == y_val)
    rel_after = reliability(after.max(1), after.argmax(1) == y_val)
    density = FeatureDensity.fit(h_tr, np.asarray(labels)[train], h_val, len(model.class_names))
    model.temperature = float(temperature)
    model.density = density
    ratios = density.ratio(h_val)
    pixel_report = {}
    if pixel_components > 0:
        model.pixel_density = PixelDensity.fit(
            train_frames, val_frames, n_components=pixel_components, seed=seed
        )
        pixel_report = {
            "pixel_ood_components": int(model.pixel_density.components.shape[0]),
            "pixel_ood_side": model.pixel_density.side,
            "pixel_ood_reference": float(model.pixel_density.reference),
        }
    return {
        "temperature": float(temperature),
        "ece_before": float(rel_before["ece"]),
        "ece_after": float(rel_after["ece"]),
        "n_val_frames": len(val),
        "ood_reference": float(density.reference),
        "ood_val_ratio_median": float(np.median(ratios)),
        "ood_density_frames": len(train),
        **pixel_report,
        "reliability_before": rel_before,
        "reliability_after": rel_after,
    }
