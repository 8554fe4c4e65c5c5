"""A ConditionNET-style vision-language classifier of (frame, skill description).

Following the paper's reference (Sliwowski et al., ConditionNET, 2024), the model maps a camera
frame ``F`` and a skill description ``a_nl`` to ``O(X = x | F, a_nl)`` over the classes
{pre, effect, unsatisfied}:

1. Visual tokens: a small convolutional stem (three stride-2 convolutions; no pretrained
   weights can be downloaded here) turns the ``S x S`` frame into ``(S/8)^2`` patch tokens.
2. State transformer: a cls token plus the patch tokens, with learned position embeddings.
3. Text encoder: word-level tokens (:class:`WordTokenizer`) -> embedding -> transformer ->
   mean over the non-padding words: one text embedding per description.
4. Condition transformer over [condition cls, text embedding, refined visual tokens], with a
   learned type embedding per kind of token.
5. MLP head on the condition cls token -> logits over the classes.

Frames are resized to ``S x S`` with ``cv2.INTER_AREA`` (the aspect ratio is not kept; training
and inference resize the same way), scaled to [0, 1] and normalised with the per-channel mean and
standard deviation of the training frames, which are stored with the weights. The default
``S = 64`` runs in about 1-2 ms per frame at batch 1 on one CPU thread (see ``detectors.bench``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.modules import module as _module_state

from detectors.calibration import FeatureDensity, frame_ood_ratio, softmax
from detectors.io import (
    CHECKSUM_KEY,
    check_format,
    contents_sha256,
    corrupted_file_error,
    missing_file_error,
    unreadable_file_error,
    verify_checksum,
)
from detectors.pixel_density import PixelDensity

VLM_FORMAT = "moe-demo/vlm"
# 2: the header carries "sha256", the checksum of the weights and header (version 1 had none).
VLM_FORMAT_VERSION = 2
CLASS_NAMES: tuple[str, ...] = ("pre", "effect", "unsatisfied")
PAD, UNK = "<pad>", "<unk>"
PAD_ID, UNK_ID = 0, 1  # their indices in every vocabulary (WordTokenizer checks)
# ConditionNet.text_parts: the condition tokens [cls, text] (B, 2, d), the normalised text (B, d)
TextParts = tuple[torch.Tensor, torch.Tensor]


class WordTokenizer:
    """Lower-case word tokenizer with a fixed vocabulary; unknown words map to ``<unk>``.

    Args:
        vocab: Token list; index 0 must be ``<pad>`` and index 1 ``<unk>``.
        max_len: Sequences are padded or truncated to this many tokens.
    """

    _WORD = re.compile(r"[a-z0-9]+")

    def __init__(self, vocab: Sequence[str], max_len: int) -> None:
        if list(vocab[:2]) != [PAD, UNK]:
            raise ValueError(f"vocabulary must start with {PAD!r}, {UNK!r}; got {list(vocab[:2])}")
        self.vocab = list(vocab)
        self.index = {w: i for i, w in enumerate(self.vocab)}
        self.max_len = int(max_len)

    @classmethod
    def build(cls, descriptions: Iterable[str], max_len: int | None = None) -> WordTokenizer:
        """Vocabulary of every word in ``descriptions`` (e.g. all skill descriptions of a task)."""
        descriptions = list(descriptions)
        words = sorted({w for d in descriptions for w in cls.words(d)})
        longest = max((len(cls.words(d)) for d in descriptions), default=1)
        return cls([PAD, UNK, *words], max_len=max_len or max(longest, 1))

    @classmethod
    def words(cls, text: str) -> list[str]:
        return cls._WORD.findall(text.lower())

    def encode(self, text: str) -> list[int]:
        """Token ids, padded to ``max_len``; an empty text becomes a single ``<unk>``."""
        ids = [self.index.get(w, UNK_ID) for w in self.words(text)][: self.max_len] or [UNK_ID]
        return ids + [PAD_ID] * (self.max_len - len(ids))


def _encoder(d: int, heads: int, layers: int, dropout: float) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(
        d,
        heads,
        dim_feedforward=2 * d,
        dropout=dropout,
        activation="gelu",
        batch_first=True,
        norm_first=True,
    )
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


class _InferenceEncoder:
    """Runs an unmasked ``nn.TransformerEncoder`` as ``encoder(x)`` does, in inference without
    the module's per-call checks.

    With no mask, no grad, eval mode, no hooks and a CPU or CUDA tensor,
    ``TransformerEncoder.forward`` hands each layer to ``TransformerEncoderLayer.forward``, which
    calls ``torch._transformer_encoder_layer_fwd`` with exactly the arguments below: the same
    kernel, so the same bits (``tests/test_detectors_vlm.py``). The two forwards' checks (one
    walks every submodule for hooks) cost a fifth of a frame's inference. Whatever else
    (training, grad, hooks, autocast, the fast path turned off, a layer that never takes it)
    goes through the module.
    """

    def __init__(self, encoder: nn.TransformerEncoder):
        self.encoder = encoder
        self.layers = list(encoder.layers)
        self.modules = list(encoder.modules())  # the tree is fixed once built
        self.fusable = encoder.norm is None and all(map(self._fusable, self.layers))
        # Each layer with the submodules whose parameters the fused op takes
        self._parts = [
            (layer, layer.self_attn, layer.self_attn.out_proj)
            + (layer.norm1, layer.norm2, layer.linear1, layer.linear2)
            for layer in self.layers
        ]

    @staticmethod
    def _fusable(layer: nn.TransformerEncoderLayer) -> bool:
        """The static conditions of ``TransformerEncoderLayer.forward``'s fast path."""
        attn = layer.self_attn
        return bool(
            attn.batch_first
            and attn.in_proj_bias is not None
            and attn._qkv_same_embed_dim
            and layer.activation_relu_or_gelu
            and layer.norm1.eps == layer.norm2.eps
            and attn.num_heads % 2 == 0
        )

    def _fused(self, x: torch.Tensor) -> bool:
        """Whether ``encoder(x)`` would take the fused op in every layer now."""
        return (
            self.fusable
            and not self.encoder.training
            and not torch.is_grad_enabled()
            and x.dim() == 3
            and x.device.type in ("cpu", "cuda")
            and not torch.is_autocast_enabled()
            and torch.backends.mha.get_fastpath_enabled()
            and not _module_state._global_forward_hooks
            and not _module_state._global_forward_pre_hooks
            and not any(m._forward_hooks or m._forward_pre_hooks for m in self.modules)
        )

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if not self._fused(x):
            return self.encoder(x)
        for layer, attn, out_proj, norm1, norm2, linear1, linear2 in self._parts:
            # The parameters from each module's own table, which is where attribute access
            # finds them (Module.__getattr__), at a twentieth of its cost: the 24 attribute
            # lookups a layer took cost 23 us, a sixth of the fused op itself.
            a, o = attn._parameters, out_proj._parameters
            n1, n2 = norm1._parameters, norm2._parameters
            f1, f2 = linear1._parameters, linear2._parameters
            x = torch._transformer_encoder_layer_fwd(
                x,
                attn.embed_dim,
                attn.num_heads,
                a["in_proj_weight"],
                a["in_proj_bias"],
                o["weight"],
                o["bias"],
                layer.activation_relu_or_gelu == 2,
                layer.norm_first,
                norm1.eps,
                n1["weight"],
                n1["bias"],
                n2["weight"],
                n2["bias"],
                f1["weight"],
                f1["bias"],
                f2["weight"],
                f2["bias"],
                None,  # merged mask: neither a src_mask nor a key padding mask
                None,  # its type
            )
        return x


class _DirectCalls:
    """Whether computing a module's ``forward`` directly is, just now, what calling the module
    does, for each of some modules and their submodules.

    ``Module.__call__`` goes straight to ``forward`` when the module has no hook of any kind,
    no global hook is set, nothing is being traced and the module is not compiled (the first
    branch of ``Module._call_impl``): then a direct call runs the same ops, so gives the same
    bits, without the dispatch's few microseconds per call (about twenty calls a frame around
    the encoders). Any hook, a trace or a compiled module sends every call through the modules.
    """

    def __init__(self, *modules: nn.Module):
        self.modules = [m for root in modules for m in root.modules()]  # fixed once built

    def ready(self) -> bool:
        return not (
            _module_state._global_forward_hooks
            or _module_state._global_forward_pre_hooks
            or _module_state._global_backward_hooks
            or _module_state._global_backward_pre_hooks
            or torch._C._get_tracing_state()
            or any(
                m._forward_hooks
                or m._forward_pre_hooks
                or m._backward_hooks
                or m._backward_pre_hooks
                or m._compiled_call_impl is not None
                for m in self.modules
            )
        )


def _apply(module: nn.Module, x: torch.Tensor, direct: bool) -> torch.Tensor:
    """``module(x)``; with ``direct`` (:meth:`_DirectCalls.ready`) as its ``forward`` computes
    it (:func:`_forward`), a ``Sequential``'s layers one by one as its own ``forward`` runs
    them."""
    if not direct:
        return module(x)
    if type(module) is nn.Sequential:
        for layer in module:
            x = _forward(layer, x)
        return x
    return _forward(module, x)


def _forward(layer: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``layer.forward(x)``. For the network's plain layers (convolution, batch norm in eval
    mode, GELU, layer norm, linear) the functional op that ``forward`` calls, with the arguments
    it passes, the parameters and buffers read from the layer's own tables (where attribute
    access finds them, through ``Module.__getattr__`` at 0.8 us a lookup): the same op on the
    same tensors. The forwards' own Python (a batch norm's mode logic above all) was a sixth of
    a frame's inference on a busy machine. Any other layer or state (training batch norm, a
    padding mode, a subclass) goes through its ``forward``."""
    kind, p = type(layer), layer._parameters
    if kind is nn.Conv2d and layer.padding_mode == "zeros":
        return F.conv2d(
            x, p["weight"], p["bias"], layer.stride, layer.padding, layer.dilation, layer.groups
        )
    if kind is nn.BatchNorm2d and not layer.training and x.dim() == 4:
        mean, var = layer._buffers["running_mean"], layer._buffers["running_var"]
        if mean is not None and var is not None:  # eval mode normalises with the buffers
            momentum = 0.0 if layer.momentum is None else layer.momentum
            return F.batch_norm(x, mean, var, p["weight"], p["bias"], False, momentum, layer.eps)
    if kind is nn.GELU:
        return F.gelu(x, approximate=layer.approximate)
    if kind is nn.LayerNorm:
        return F.layer_norm(x, layer.normalized_shape, p["weight"], p["bias"], layer.eps)
    if kind is nn.Linear:
        return F.linear(x, p["weight"], p["bias"])
    return layer.forward(x)


class ConditionNet(nn.Module):
    """The network (see the module docstring).

    Args:
        vocab_size: Number of tokens (with ``<pad>`` = 0).
        max_text_len: Token sequence length.
        n_classes: Number of output classes.
        img_size: Input side length S in pixels (a multiple of 16).
        d_model: Token width.
        n_heads: Attention heads.
        state_layers: Layers of the state (visual) transformer.
        text_layers: Layers of the text encoder.
        cond_layers: Layers of the condition transformer.
        dropout: Dropout in the transformers.
    """

    # Ten hyper-parameters, kept as keyword arguments on purpose: a model file stores them as
    # its ``arch`` mapping and rebuilds the network with ``ConditionNet(**arch)``, so these
    # names and defaults are the file format (the shipped models/*/vlm.pt load through them).
    def __init__(
        self,
        vocab_size: int,
        max_text_len: int,
        n_classes: int = 3,
        img_size: int = 64,
        d_model: int = 48,
        n_heads: int = 4,
        state_layers: int = 1,
        text_layers: int = 1,
        cond_layers: int = 1,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if img_size % 16:
            raise ValueError(f"img_size must be a multiple of 8, got {img_size}")
        d = d_model
        self.stem = nn.Sequential(
            nn.Conv2d(3, 16, 3, stride=2, padding=1),
            nn.BatchNorm2d(16),
            nn.GELU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),
            nn.BatchNorm2d(32),
            nn.GELU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1),
            nn.BatchNorm2d(64),
            nn.GELU(),
            nn.Conv2d(64, d, 2, stride=2),  # 2x2 patches of the S/8 feature map
        )
        n_patch = (img_size // 16) ** 2
        # Patch tokens are layer-normalised and the position embeddings start at a comparable
        # scale: with a tiny initial position code, "where" is drowned by "what" and training
        # sits on a long plateau.
        self.patch_norm = nn.LayerNorm(d)
        self.vis_pos = nn.Parameter(0.5 * torch.randn(1, n_patch, d))
        self.state_cls = nn.Parameter(0.02 * torch.randn(1, 1, d))
        self.state_enc = _encoder(d, n_heads, state_layers, dropout)
        self.tok_emb = nn.Embedding(vocab_size, d, padding_idx=0)
        self.txt_pos = nn.Parameter(0.02 * torch.randn(1, max_text_len, d))
        self.text_enc = _encoder(d, n_heads, text_layers, dropout)
        self.cond_cls = nn.Parameter(0.02 * torch.randn(1, 1, d))
        self.type_emb = nn.Parameter(0.02 * torch.randn(3, d))  # cls, text, visual
        self.cond_enc = _encoder(d, n_heads, cond_layers, dropout)
        self.out_norm = nn.LayerNorm(d)
        self.head = nn.Sequential(
            nn.LayerNorm(2 * d), nn.Linear(2 * d, d), nn.GELU(), nn.Linear(d, n_classes)
        )
        # The unmasked encoders, run in inference without the modules' per-call checks
        self._state_enc_fast = _InferenceEncoder(self.state_enc)
        self._cond_enc_fast = _InferenceEncoder(self.cond_enc)
        # The modules around them, called without Module.__call__'s dispatch while that is the
        # same
        self._direct_calls = _DirectCalls(self.stem, self.patch_norm, self.out_norm, self.head)

    def encode_text(self, tokens: torch.Tensor) -> torch.Tensor:
        """(B, L) token ids -> (B, d) text embeddings (mean over non-padding words)."""
        pad = tokens == 0
        t = self.text_enc(self.tok_emb(tokens) + self.txt_pos, src_key_padding_mask=pad)
        keep = (~pad).unsqueeze(-1).to(t.dtype)
        return (t * keep).sum(1) / keep.sum(1).clamp(min=1.0)

    def forward_with_text(self, images: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) normalised images and (B, d) text embeddings -> (B, C) logits."""
        return self.hidden_and_logits(images, text)[1]

    def hidden_with_text(self, images: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """(B, 2d) features the head classifies (its input): what the OOD score measures."""
        direct = self._direct_calls.ready()
        return self._hidden(images, self._text_parts(text, direct), direct)

    def hidden_and_logits(
        self,
        images: torch.Tensor,
        text: torch.Tensor,
        text_parts: TextParts | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 2d) features (:meth:`hidden_with_text`) and the head's (B, C) logits on them.
        ``text_parts``: :meth:`text_parts` of ``text``, from a caller that keeps them."""
        direct = self._direct_calls.ready()
        parts = self._text_parts(text, direct) if text_parts is None else text_parts
        hidden = self._hidden(images, parts, direct)
        return hidden, _apply(self.head, hidden, direct)

    def text_parts(self, text: torch.Tensor) -> TextParts:
        """What the features take from the (B, d) text embeddings alone: the condition
        transformer's first two tokens, [condition cls, text] (B, 2, d), and the normalised
        text of the bilinear term (B, d). The same for every frame of one description."""
        return self._text_parts(text, self._direct_calls.ready())

    def _text_parts(self, text: torch.Tensor, direct: bool) -> TextParts:
        b = text.shape[0]
        prefix = torch.cat(
            [
                (self.cond_cls + self.type_emb[0]).expand(b, -1, -1),
                (text + self.type_emb[1]).unsqueeze(1),
            ],
            dim=1,
        )
        return prefix, _apply(self.out_norm, text, direct)

    def _hidden(self, images: torch.Tensor, text_parts: TextParts, direct: bool) -> torch.Tensor:
        prefix, text_normed = text_parts
        patches = _apply(self.stem, images, direct).flatten(2).transpose(1, 2)
        v = _apply(self.patch_norm, patches, direct) + self.vis_pos
        b = v.shape[0]
        v = self._state_enc_fast(torch.cat([self.state_cls.expand(b, -1, -1), v], dim=1))
        # [condition cls, text, visual tokens]: concatenation copies values, so the kept prefix
        # joined to the visual tokens is the sequence one concatenation of the three made
        out = self._cond_enc_fast(torch.cat([prefix, v + self.type_emb[2]], dim=1))
        # Beside the condition cls token, the head sees a multiplicative text-state term: it
        # makes "does the scene match *this* description" a first-order feature, which the
        # additive attention path only learns slowly on small datasets.
        bilinear = _apply(self.out_norm, out[:, 2], direct) * text_normed
        return torch.cat([out[:, 0], bilinear], dim=-1)

    def forward(self, images: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) normalised images and (B, L) token ids -> (B, C) logits."""
        return self.forward_with_text(images, self.encode_text(tokens))


def resize_frames(frames: np.ndarray, size: int) -> np.ndarray:
    """(N, H, W, 3) or (H, W, 3) uint8 -> same layout at ``size x size`` (cv2.INTER_AREA)."""
    if frames.shape[-3:-1] == (size, size):
        return frames
    if frames.ndim == 3:  # one frame, the camera's every tick: no batch to build
        return cv2.resize(frames, (size, size), interpolation=cv2.INTER_AREA)
    return np.stack([cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in frames])


@dataclass(frozen=True)
class FrameNormalisation:
    """How a frame becomes the network's input: resized to ``img_size x img_size``
    (:func:`resize_frames`), scaled to [0, 1], then ``(x - mean) / std`` per channel.

    Attributes:
        img_size: Input side S in pixels.
        mean: Per-channel mean of the training frames, in [0, 1] (RGB).
        std: Per-channel standard deviation of the training frames.
    """

    img_size: int
    mean: Sequence[float]
    std: Sequence[float]


@dataclass(frozen=True)
class VLMCalibration:
    """What calibration on held-out frames fitted (:func:`detectors.vlm_train.calibrate_vlm`);
    the defaults are an uncalibrated model without OOD score.

    Attributes:
        temperature: Softmax temperature T (:func:`detectors.calibration.fit_temperature`);
            probabilities are ``softmax(logits / T)``. 1: uncalibrated.
        density: The training frames' feature density (:class:`FeatureDensity`), for the
            out-of-distribution ratio of :meth:`VLMModel.predict`; None: no OOD score.
        ood_band: ``(full, zero)``: the VLM expert keeps its whole confidence up to OOD ratio
            ``full`` and none from ``zero`` on (:func:`in_distribution_weight`).
        pixel_density: The training frames' density in pixel space
            (:class:`~detectors.pixel_density.PixelDensity`): a second OOD ratio, of the scene
            the camera sees rather than of the network's features; None: none.
    """

    temperature: float = 1.0
    density: FeatureDensity | None = None
    ood_band: tuple[float, float] = (1.0, 2.0)
    pixel_density: PixelDensity | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.temperature < math.inf:
            raise ValueError(f"temperature must be a positive number, got {self.temperature}")
        band = self.ood_band
        if not 0.0 < band[0] < band[1]:
            raise ValueError(f"ood_band must be (full, zero) with 0 < full < zero, got {band}")


class VLMModel:
    """Trained network plus everything needed to use it: vocabulary, normalisation, classes.

    Args:
        net: The network (put in eval mode).
        tokenizer: Word tokenizer the network was trained with.
        normalisation: Input size and the training frames' channel statistics.
        arch: Keyword arguments that rebuild ``net`` (saved with the weights).
        class_names: Output classes in logit order.
        provenance: Free-form record of what made the model (scenario, seed, data, report).
        calibration: Temperature and OOD densities (default: uncalibrated, no OOD score);
            they become the attributes ``temperature``, ``density``, ``ood_band`` and
            ``pixel_density``, which calibration sets in place.
    """

    def __init__(
        self,
        net: ConditionNet,
        tokenizer: WordTokenizer,
        normalisation: FrameNormalisation,
        arch: Mapping,
        class_names: Sequence[str] = CLASS_NAMES,
        provenance: Mapping | None = None,
        calibration: VLMCalibration | None = None,
    ) -> None:
        cal = calibration if calibration is not None else VLMCalibration()
        self.net = net.eval()
        self.temperature = float(cal.temperature)
        self.density = cal.density
        self.pixel_density = cal.pixel_density
        self.ood_band = (float(cal.ood_band[0]), float(cal.ood_band[1]))
        self.tokenizer = tokenizer
        self.img_size = int(normalisation.img_size)
        self.mean = np.asarray(normalisation.mean, dtype=np.float32).reshape(3)
        self.std = np.asarray(normalisation.std, dtype=np.float32).reshape(3)
        self.arch = dict(arch)
        self.class_names = tuple(class_names)
        self.provenance = dict(provenance or {})
        self._text_cache: dict[str, tuple[torch.Tensor, TextParts]] = {}
        # Folding the normalisation into one multiply-add on the uint8 frame.
        # Per channel, shaped to broadcast over a channels-first (N, 3, S, S) batch.
        self._scale_chw = (1.0 / (255.0 * self.std)).astype(np.float32)[:, None, None]
        self._shift_chw = (-self.mean / self.std).astype(np.float32)[:, None, None]

    def to_tensor(self, frames: np.ndarray) -> torch.Tensor:
        """uint8 (N, H, W, 3) or (H, W, 3) RGB -> normalised float (N, 3, S, S)."""
        batch = resize_frames(np.asarray(frames), self.img_size)
        batch = batch[None] if batch.ndim == 3 else batch
        # Cast to float32 while moving the channels first (one pass, the cast is exact), then
        # the multiply-add in place: the same float32 operations per element as a separate
        # cast, scale and shift, in fewer passes over the batch.
        x = np.empty((len(batch), 3, *batch.shape[1:3]), dtype=np.float32)
        np.copyto(x, batch.transpose(0, 3, 1, 2))
        x *= self._scale_chw
        x += self._shift_chw
        return torch.from_numpy(x)

    def tokens(self, descriptions: Sequence[str]) -> torch.Tensor:
        return torch.tensor([self.tokenizer.encode(d) for d in descriptions], dtype=torch.long)

    def text_embedding(self, description: str) -> torch.Tensor:
        """(1, d) embedding of one description, cached (descriptions repeat every tick)."""
        return self._text(description)[0]

    def _text(self, description: str) -> tuple[torch.Tensor, TextParts]:
        """A description's embedding and its :meth:`ConditionNet.text_parts`, made once."""
        cached = self._text_cache.get(description)
        if cached is None:
            with torch.inference_mode():
                emb = self.net.encode_text(self.tokens([description]))
                cached = emb, self.net.text_parts(emb)
            self._text_cache[description] = cached
        return cached

    def predict(self, frame: np.ndarray, description: str) -> tuple[np.ndarray, float]:
        """``(O(X | F, a_nl), OOD ratio)`` for one uint8 (H, W, 3) RGB frame.

        The probabilities (shape (n_classes,)) are temperature-scaled; the ratio is the larger
        of the frame's feature-density and pixel-density ratios
        (:func:`~detectors.calibration.frame_ood_ratio`; NaN without either density).
        """
        probs, features, pixels = self.predict_with_ood_parts(frame, description)
        return probs, frame_ood_ratio(features, pixels)

    def predict_with_ood_parts(
        self, frame: np.ndarray, description: str
    ) -> tuple[np.ndarray, float, float]:
        """``(O(X | F, a_nl), feature-density ratio, pixel-density ratio)`` for one frame; a
        ratio is NaN where the model carries no such density."""
        with torch.inference_mode():
            text, parts = self._text(description)
            hidden, logits = self.net.hidden_and_logits(self.to_tensor(frame), text, parts)
            logits = logits.numpy()
        probs = softmax(logits, self.temperature)[0]  # in float64: sums to 1 within 1e-16
        features = pixels = math.nan
        if self.density is not None:
            features = float(self.density.ratio(hidden.numpy())[0])
        if self.pixel_density is not None:
            pixels = float(self.pixel_density.ratio(frame)[0])
        return probs, features, pixels

    def predict_proba(self, frame: np.ndarray, description: str) -> np.ndarray:
        """``O(X | F, a_nl)`` for one uint8 (H, W, 3) RGB frame: shape (n_classes,)."""
        return self.predict(frame, description)[0]

    def hidden_and_logits_batch(
        self, frames: np.ndarray, descriptions: Sequence[str], batch_size: int = 256
    ) -> tuple[np.ndarray, np.ndarray]:
        """The head's input features (N, 2d) and the raw logits (N, C), not temperature-scaled
        (what calibration fits on)."""
        hidden, logits = [], []
        with torch.inference_mode():
            for s in range(0, len(frames), batch_size):
                x = self.to_tensor(frames[s : s + batch_size])
                text = self.net.encode_text(self.tokens(descriptions[s : s + batch_size]))
                h, z = self.net.hidden_and_logits(x, text)
                hidden.append(h.numpy())
                logits.append(z.numpy())
        if not hidden:
            d = int(self.net.head[0].normalized_shape[0])  # the head's input width
            return np.zeros((0, d)), np.zeros((0, len(self.class_names)))
        return np.concatenate(hidden).astype(float), np.concatenate(logits).astype(float)

    def predict_proba_batch(
        self, frames: np.ndarray, descriptions: Sequence[str], batch_size: int = 256
    ) -> np.ndarray:
        """Class probabilities for (N, H, W, 3) frames and N descriptions: shape (N, C)."""
        _, logits = self.hidden_and_logits_batch(frames, descriptions, batch_size)
        return softmax(logits, self.temperature)

    def ood_ratio_batch(
        self, frames: np.ndarray, descriptions: Sequence[str], batch_size: int = 256
    ) -> np.ndarray:
        """(N,) OOD ratios, as :meth:`predict` gives them (NaN without a density)."""
        hidden, _ = self.hidden_and_logits_batch(frames, descriptions, batch_size)
        n = len(hidden)
        features = np.full(n, np.nan) if self.density is None else self.density.ratio(hidden)
        if self.pixel_density is None:
            return features
        chunks = [
            self.pixel_density.ratio(frames[s : s + batch_size]) for s in range(0, n, batch_size)
        ]
        pixels = np.concatenate(chunks) if chunks else np.zeros(0)
        return frame_ood_ratio(features, pixels)

    # ------------------------------------------------------------------------------------ I/O
    def save(self, path: str | Path) -> None:
        """Write weights, vocabulary, normalisation, classes, provenance and their checksum.

        One torch file; its header's ``sha256`` is :func:`detectors.io.contents_sha256` of the
        other header entries and every tensor of the state dict (see :func:`_blob_sha256`).
        """
        blob = self.to_blob()
        blob[CHECKSUM_KEY] = _blob_sha256(blob)
        torch.save(blob, Path(path))

    def to_blob(self) -> dict:
        """What :meth:`save` writes, but the checksum: :meth:`from_blob` rebuilds the model."""
        blob = {
            "format": VLM_FORMAT,
            "format_version": VLM_FORMAT_VERSION,
            "arch": self.arch,
            "state_dict": self.net.state_dict(),
            "vocab": self.tokenizer.vocab,
            "max_len": self.tokenizer.max_len,
            "img_size": self.img_size,
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "class_names": list(self.class_names),
            "provenance": _plain(self.provenance),
            "temperature": self.temperature,
            "ood": None if self.density is None else self.density.to_dict(),
            "ood_band": list(self.ood_band),
        }
        # The key only with a pixel density: a model without one (the shipped pouring VLM)
        # saves the header, and so the checksum, of the file it was loaded from.
        if self.pixel_density is not None:
            blob["pixel_ood"] = self.pixel_density.to_dict()
        return blob

    @classmethod
    def from_blob(cls, blob: dict) -> VLMModel:
        """The model a weights file's contents describe (its layout: :meth:`save`)."""
        net = ConditionNet(**blob["arch"])
        net.load_state_dict(blob["state_dict"])
        return cls(
            net,
            WordTokenizer(blob["vocab"], blob["max_len"]),
            FrameNormalisation(blob["img_size"], blob["mean"], blob["std"]),
            arch=blob["arch"],
            class_names=blob["class_names"],
            provenance=blob["provenance"],
            calibration=_calibration_of(blob),
        )

    @classmethod
    def load(cls, path: str | Path, rebuild_hint: str = "moe-demo train TASK") -> VLMModel:
        """Read a file written by :meth:`save`, verifying its checksum.

        Raises:
            FormatVersionError: The file is not a VLM file of this format version; the message
                names ``rebuild_hint``, the command that rebuilds it.
            ModelFileError: (a FormatVersionError) The file does not exist, cannot be read,
                fails its checksum or does not fit the network it describes.
        """
        path, what = Path(path), "VLM weights"
        if not path.exists():
            raise missing_file_error(path, what, rebuild_hint)
        try:
            blob = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # a pickle of another layout, a truncated file, ...
            raise unreadable_file_error(path, what, rebuild_hint, exc) from exc
        check_format(blob, VLM_FORMAT, VLM_FORMAT_VERSION, path, what, rebuild_hint)
        try:
            digest = _blob_sha256(blob)
        except (KeyError, TypeError, AttributeError, RuntimeError) as exc:
            raise corrupted_file_error(
                path, what, rebuild_hint, f"its state dict is not a mapping of tensors ({exc})"
            ) from exc
        verify_checksum(blob, digest, path, what, rebuild_hint)
        try:
            return cls.from_blob(blob)
        # The checksum matched, so the writer itself wrote something inconsistent.
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise corrupted_file_error(
                path, what, rebuild_hint, f"its contents are inconsistent ({exc})"
            ) from exc


def _calibration_of(blob: Mapping) -> VLMCalibration:
    """A weights file's calibration. A file may lack any of its entries (a model saved
    uncalibrated has no temperature or density): each absent one takes its uncalibrated
    default."""
    ood, pixel_ood = blob.get("ood"), blob.get("pixel_ood")
    return VLMCalibration(
        temperature=float(blob.get("temperature", 1.0)),
        density=None if ood is None else FeatureDensity.from_dict(ood),
        ood_band=tuple(blob.get("ood_band", (1.0, 2.0))),
        pixel_density=None if pixel_ood is None else PixelDensity.from_dict(pixel_ood),
    )


def _blob_sha256(blob: Mapping) -> str:
    """Checksum of a VLM file's contents: its header (all but the tensors and the checksum)
    and every state-dict tensor's raw bytes, in name order (see ``contents_sha256``)."""
    header = {k: v for k, v in blob.items() if k not in ("state_dict", CHECKSUM_KEY)}
    blocks = []
    for name, t in blob["state_dict"].items():
        t = t.detach().cpu().contiguous()
        # Bytes through a uint8 view: works for every dtype, also those numpy lacks (bfloat16).
        raw = t.reshape(-1).view(torch.uint8).numpy().tobytes()
        blocks.append((name, str(t.dtype), tuple(t.shape), raw))
    return contents_sha256(header, blocks)


def _plain(obj: object) -> object:
    """Reduce to types ``torch.load(weights_only=True)`` accepts (numbers, str, lists, dicts)."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return str(obj)
