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
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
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
    FrameNormalisation,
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


@dataclass(frozen=True)
class LabelledFrames:
    """A VLM training set, one entry per frame.

    Attributes:
        frames: uint8 RGB frames, (N, H, W, 3).
        descriptions: The skill description of each frame, (N,).
        labels: Class index of each frame, (N,).
        episode_ids: Episode of each frame, (N,); the held-out split is by episode.
    """

    frames: np.ndarray
    descriptions: Sequence[str]
    labels: np.ndarray
    episode_ids: np.ndarray

    def check(self, class_names: Sequence[str]) -> None:
        """Raise ValueError unless the arrays are one consistent set over ``class_names``."""
        frames, labels, episode_ids = self.frames, self.labels, self.episode_ids
        n = len(frames)
        if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
            raise ValueError(
                f"frames must be uint8 (N, H, W, 3), got {frames.dtype} {frames.shape}"
            )
        if len(self.descriptions) != n or labels.shape != (n,) or episode_ids.shape != (n,):
            raise ValueError(
                f"need one description, label and episode id per frame: {n} frames, "
                f"{len(self.descriptions)} descriptions, labels {labels.shape}, "
                f"episodes {episode_ids.shape}"
            )
        n_cls = len(class_names)
        if n and (labels.min() < 0 or labels.max() >= n_cls):
            raise ValueError(f"labels must be in [0, {n_cls}) for classes {list(class_names)}")


@dataclass(frozen=True)
class _Tensors:
    """The training set as the optimisation reads it (every frame resized, on the CPU)."""

    images: torch.Tensor  # uint8 (N, 3, S, S)
    tokens: torch.Tensor  # (N, L) token ids
    labels: torch.Tensor  # (N,) class indices
    episodes: torch.Tensor  # (N,) episode codes 0..E-1
    mean: torch.Tensor  # (1, 3, 1, 1) channel means in [0, 1]
    std: torch.Tensor  # (1, 3, 1, 1) channel standard deviations
    train: torch.Tensor  # indices of the training frames
    val: torch.Tensor  # indices of the held-out frames

    def normalised(self, idx: torch.Tensor) -> torch.Tensor:
        """The frames ``idx``, scaled to [0, 1] and normalised (no augmentation)."""
        return (self.images[idx].float() / 255.0 - self.mean) / self.std


@dataclass
class _Run:
    """What the optimisation loop produced."""

    best_loss: float
    best_epoch: int
    best_state: dict
    history: list[dict]
    stopped_by: str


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
    data = LabelledFrames(
        np.asarray(frames), descriptions, np.asarray(labels), np.asarray(episode_ids)
    )
    data.check(class_names)
    n_cls = len(class_names)

    t0 = time.perf_counter()
    small = resize_frames(data.frames, cfg.img_size)
    tok = WordTokenizer.build(vocab_descriptions or sorted(set(descriptions)))
    tr, va = split_by_episode(data.episode_ids, cfg.val_fraction, cfg.seed)
    mean = small[tr].reshape(-1, 3).mean(0) / 255.0
    std = np.maximum(small[tr].reshape(-1, 3).std(0) / 255.0, 1e-3)
    arch = _arch(tok, n_cls, cfg)
    tensors = _tensors(small, data, tok, (mean, std), (tr, va))
    with _seeded(cfg):
        net = ConditionNet(**arch)
        run = _optimise(net, tensors, cfg, n_cls, t0)
        net.load_state_dict(run.best_state)
        evaluated = _evaluate(net, tensors, tensors.val, n_cls) if len(tensors.val) else None
    report = _report(data.episode_ids, (tr, va), run, evaluated, cfg, t0)
    summary = {k: report[k] for k in ("n_train", "n_val", "best_epoch", "val_acc", "val_loss")}
    model = VLMModel(
        net,
        tok,
        FrameNormalisation(cfg.img_size, mean, std),
        arch=arch,
        class_names=class_names,
        provenance={**dict(provenance or {}), "train": summary, "config": report["config"]},
    )
    if cfg.calibrate and len(tensors.val) and len(tensors.train):
        calibration = calibrate_vlm(
            model, data, tr, va, cfg.seed, pixel_components=cfg.pixel_density_components
        )
        report["calibration"] = calibration
        model.provenance["calibration"] = {
            k: v for k, v in calibration.items() if not k.startswith("reliability")
        }
    return model, report


def _arch(tok: WordTokenizer, n_classes: int, cfg: VLMTrainConfig) -> dict:
    """The network's keyword arguments, as the model file stores them (``arch``)."""
    return {
        "vocab_size": len(tok.vocab),
        "max_text_len": tok.max_len,
        "n_classes": n_classes,
        "img_size": cfg.img_size,
        "d_model": cfg.d_model,
        "n_heads": cfg.n_heads,
        "state_layers": cfg.state_layers,
        "text_layers": cfg.text_layers,
        "cond_layers": cfg.cond_layers,
        "dropout": cfg.dropout,
    }


def _tensors(
    small: np.ndarray,
    data: LabelledFrames,
    tok: WordTokenizer,
    stats: tuple[np.ndarray, np.ndarray],
    split: tuple[np.ndarray, np.ndarray],
) -> _Tensors:
    """The set as tensors: ``small`` (the resized frames), token ids, labels, episode codes,
    the channel ``stats`` (mean, std) and the ``split`` (train, val masks) as indices."""
    _, ep_codes = np.unique(data.episode_ids, return_inverse=True)
    mean, std = stats
    return _Tensors(
        images=torch.from_numpy(np.ascontiguousarray(small.transpose(0, 3, 1, 2))),
        tokens=torch.tensor([tok.encode(d) for d in data.descriptions], dtype=torch.long),
        labels=torch.from_numpy(data.labels.astype(np.int64)),
        episodes=torch.from_numpy(ep_codes.astype(np.int64)),
        mean=torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1),
        std=torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1),
        train=torch.from_numpy(np.flatnonzero(split[0])),
        val=torch.from_numpy(np.flatnonzero(split[1])),
    )


@contextmanager
def _seeded(cfg: VLMTrainConfig) -> Iterator[None]:
    """torch's global generator seeded with ``cfg.seed`` and ``cfg.num_threads`` threads;
    the caller's generator state and thread count come back afterwards."""
    threads = torch.get_num_threads()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        if cfg.num_threads:
            torch.set_num_threads(cfg.num_threads)
        try:
            yield
        finally:
            torch.set_num_threads(threads)


def _evaluate(
    net: ConditionNet, data: _Tensors, idx: torch.Tensor, n_cls: int
) -> tuple[float, float, np.ndarray]:
    """Mean cross-entropy, accuracy and confusion matrix (rows: truth) on the frames ``idx``."""
    net.eval()
    conf = np.zeros((n_cls, n_cls), dtype=np.int64)
    loss_sum = 0.0
    with torch.inference_mode():
        for s in range(0, len(idx), 512):
            b = idx[s : s + 512]
            logits = net(data.normalised(b), data.tokens[b])
            loss_sum += float(F.cross_entropy(logits, data.labels[b], reduction="sum"))
            np.add.at(conf, (data.labels[b].numpy(), logits.argmax(1).numpy()), 1)
    return loss_sum / max(len(idx), 1), np.trace(conf) / max(len(idx), 1), conf


def _optimise(
    net: ConditionNet, data: _Tensors, cfg: VLMTrainConfig, n_cls: int, t0: float
) -> _Run:
    """AdamW with a one-cycle schedule, epoch by epoch, keeping the weights of the epoch with
    the lowest held-out loss (the training loss without held-out frames); stops after
    ``cfg.epochs``, on patience or on ``cfg.time_limit_s`` (counted from ``t0``)."""
    gen = torch.Generator().manual_seed(cfg.seed)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = max(1, -(-len(data.train) // cfg.batch_size))
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt,
        max_lr=cfg.lr,
        total_steps=cfg.epochs * steps_per_epoch,
        pct_start=WARMUP_FRACTION,
    )
    run = _Run(np.inf, -1, copy.deepcopy(net.state_dict()), [], "epochs")
    warmup_epochs = math.ceil(WARMUP_FRACTION * cfg.epochs)
    bar = tqdm(range(cfg.epochs), desc="train VLM", disable=not cfg.progress)
    for epoch in bar:
        train_loss = _train_epoch(net, (opt, sched), data, cfg, gen)
        row = {"epoch": epoch, "train_loss": train_loss}
        if len(data.val):
            row["val_loss"], row["val_acc"], _ = _evaluate(net, data, data.val, n_cls)
            score = row["val_loss"]
        else:
            score = row["train_loss"]
        run.history.append(row)
        bar.set_postfix({k: round(v, 4) for k, v in row.items() if k != "epoch"})
        if score < run.best_loss:
            run.best_loss, run.best_epoch = score, epoch
            run.best_state = copy.deepcopy(net.state_dict())
        # Patience counts from the end of the one-cycle warm-up at the earliest: while the
        # learning rate rises the held-out loss is noisy, and a stop there can keep the weights
        # of an early epoch (epoch 5 of a 10k-frame set gave a held-out accuracy of 0.78).
        elif epoch - max(run.best_epoch, warmup_epochs) >= cfg.patience:
            run.stopped_by = "early_stopping"
            break
        if cfg.time_limit_s is not None and time.perf_counter() - t0 > cfg.time_limit_s:
            run.stopped_by = "time_limit"
            break
    bar.close()
    return run


def _train_epoch(
    net: ConditionNet,
    optimiser: tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler],
    data: _Tensors,
    cfg: VLMTrainConfig,
    gen: torch.Generator,
) -> float:
    """One pass over the training frames in ``gen``'s order; the mean training loss."""
    opt, sched = optimiser
    net.train()
    perm = data.train[torch.randperm(len(data.train), generator=gen)]
    tot = 0.0
    for s in range(0, len(perm), cfg.batch_size):
        b = perm[s : s + cfg.batch_size]
        x = data.images[b].float() / 255.0
        if cfg.augment:
            x = _augment(x, cfg, gen)
        text = drop_text(data.tokens[b], cfg.text_dropout, gen)
        logits = net((x - data.mean) / data.std, text)
        loss = F.cross_entropy(logits, data.labels[b])
        if cfg.consistency_weight > 0:
            probs = logits.softmax(-1)
            loss = loss + cfg.consistency_weight * _consistency(
                probs, data.episodes[b], data.labels[b]
            )
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        tot += float(loss.detach()) * len(b)
    return tot / max(len(perm), 1)


def _report(
    episode_ids: np.ndarray,
    split: tuple[np.ndarray, np.ndarray],
    run: _Run,
    evaluated: tuple[float, float, np.ndarray] | None,
    cfg: VLMTrainConfig,
    t0: float,
) -> dict:
    """The training report: the split, the run, the best weights' held-out figures
    (``evaluated``: loss, accuracy, confusion; None without held-out frames), the time since
    ``t0`` and the settings."""
    tr, va = split
    val_loss, val_acc, conf = evaluated if evaluated is not None else (np.nan, np.nan, None)
    return {
        "n_train": int(tr.sum()),
        "n_val": int(va.sum()),
        "val_episodes": sorted(np.unique(episode_ids[va]).tolist()),
        "best_epoch": int(run.best_epoch),
        "epochs_run": len(run.history),
        "stopped_by": run.stopped_by,
        "val_loss": float(val_loss),
        "val_acc": float(val_acc),
        "val_confusion": None if conf is None else conf.tolist(),
        "history": run.history,
        "time_s": time.perf_counter() - t0,
        # What shaped the weights; the progress bar did not, so a quiet retrain writes the
        # same file.
        "config": {k: v for k, v in dataclasses.asdict(cfg).items() if k != "progress"},
    }


def calibrate_vlm(
    model: VLMModel,
    data: LabelledFrames,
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
    texts = list(data.descriptions)
    labels = np.asarray(data.labels)
    val = np.flatnonzero(val_mask)
    train = np.flatnonzero(train_mask)
    if len(train) > max_density_frames:  # the density needs a few thousand frames, not all
        train = np.sort(np.random.default_rng(seed).choice(train, max_density_frames, False))
    # Gathered once: the input of both densities.
    val_frames, train_frames = data.frames[val], data.frames[train]
    h_val, z_val = model.hidden_and_logits_batch(val_frames, [texts[i] for i in val])
    h_tr, _ = model.hidden_and_logits_batch(train_frames, [texts[i] for i in train])
    y_val = labels[val]
    uncalibrated = softmax(z_val)
    temperature = fit_temperature(z_val, y_val)
    calibrated = softmax(z_val, temperature)
    rel_before = reliability(uncalibrated.max(1), uncalibrated.argmax(1) == y_val)
    rel_after = reliability(calibrated.max(1), calibrated.argmax(1) == y_val)
    density = FeatureDensity.fit(h_tr, labels[train], h_val, len(model.class_names))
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
