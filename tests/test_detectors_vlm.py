"""VLM expert eqs. 6-7, expected-state tables, hold/abstain, model I/O, synthetic learning."""

import math

import cv2
import numpy as np
import pytest
import torch

from detectors import (
    CLASS_NAMES,
    ExpectedStates,
    FormatVersionError,
    GMRExpert,
    GMRSpec,
    Monitor,
    Observation,
    VLMExpert,
    VLMModel,
    VLMTrainConfig,
    load_gmr_expert,
    save_gmr_expert,
    train_vlm,
)
from detectors.bench import random_vlm
from detectors.io import GMR_FORMAT_VERSION
from detectors.vlm import verdict_probability, vlm_decision

G = ExpectedStates.from_table(
    [(0.0, 0.4, {"pre"}), (0.4, 0.6, {"pre", "effect"}), (0.6, 1.0, {"effect"})]
)


def test_expected_states_lookup_and_validation():
    assert G(0.0) == {"pre"} and G(0.4) == {"pre", "effect"} and G(1.0) == {"effect"}
    with pytest.raises(ValueError, match="contiguous"):
        ExpectedStates.from_table([(0, 0.5, {"pre"}), (0.6, 1, {"effect"})])
    with pytest.raises(ValueError, match="cover"):
        ExpectedStates.from_table([(0, 0.5, {"pre"})])
    with pytest.raises(ValueError, match="subset"):
        ExpectedStates.from_table([(0, 1, {"done"})])


def test_eqs_6_7_by_hand():
    p = [0.5, 0.3, 0.2]  # pre, effect, unsatisfied
    assert vlm_decision(p, G(0.1), CLASS_NAMES) == (False, 0.5)  # eq. 6, |g| = 1
    assert vlm_decision(p, G(0.5), CLASS_NAMES) == (False, 0.25)  # eq. 6, |g| = 2
    a, c = vlm_decision(p, G(0.9), CLASS_NAMES)  # argmax pre not in {effect}: eq. 7
    assert a and c == pytest.approx(0.5 + 0.2)
    a, c = vlm_decision([0.1, 0.2, 0.7], G(0.5), CLASS_NAMES)
    assert a and c == pytest.approx(0.7)


def test_eq_7_stays_a_probability_when_a_float32_softmax_sums_past_one():
    # torch's float32 softmax of a sharp frame: the probabilities sum to 1 + 6e-8; the
    # monitor refuses a confidence above 1, so one such frame stopped an episode.
    p = np.array([1e-8, 0.50000006, 0.50000006], np.float32)
    a, c = vlm_decision(p, G(0.1), CLASS_NAMES)  # expected {pre}, the frame says otherwise
    assert a and c == 1.0


class FakeModel:
    class_names = CLASS_NAMES

    def __init__(self):
        self.probs = np.array([0.5, 0.3, 0.2])
        self.calls = 0

    def predict_proba(self, frame, description):
        self.calls += 1
        return self.probs


def test_vlm_expert_abstains_then_holds_and_reset_clears():
    model = FakeModel()
    ex = VLMExpert(model, {"pour": G})
    ex.reset("pour")
    frame = np.zeros((8, 8, 3), np.uint8)
    o = lambda f, s: Observation(0.0, "pour", "pour", s, {}, f)  # noqa: E731
    assert ex.step(o(None, 0.1)).confidence == 0.0
    first = ex.step(o(frame, 0.9))  # pre at the end of the skill -> anomaly
    assert first.anomaly and first.confidence == pytest.approx(0.7)
    assert first.details["p_pre"] == 0.5
    assert ex.step(o(None, 0.95)) is first and model.calls == 1
    ex.reset("pour")
    assert ex.step(o(None, 0.95)).confidence == 0.0
    with pytest.raises(ValueError, match=r"unknown skill 'grasp'; known skills: \['pour'\]"):
        ex.reset("grasp")
    with pytest.raises(ValueError, match="uint8"):
        ex.step(o(frame.astype(float), 0.5))


def test_monitor_wta_with_vlm_first_on_ties():
    class Const:
        name = "gmr"

        def reset(self, skill):
            pass

        def step(self, obs):
            from detectors import ExpertOutput

            return ExpertOutput(True, 0.5)

    model = FakeModel()
    mon = Monitor({"gmr": Const(), "vlm": VLMExpert(model, {"pour": G})})
    assert mon.tie_order == ("vlm", "gmr")
    mon.reset("pour")
    d = mon.step(Observation(0.0, "pour", "pour", 0.1, {}, np.zeros((8, 8, 3), np.uint8)))
    assert d.expert == "vlm" and not d.raw  # 0.5 vs 0.5: the VLM wins the tie


def test_vlm_save_load_roundtrip_and_format_version(tmp_path):
    model = random_vlm()
    frame = np.random.default_rng(0).integers(0, 256, (48, 80, 3), dtype=np.uint8)  # resized
    p = model.predict_proba(frame, "pour the juice into the glass")
    assert p.shape == (3,) and p.sum() == pytest.approx(1.0)
    path = tmp_path / "vlm.pt"
    model.save(path)
    again = VLMModel.load(path)
    np.testing.assert_allclose(
        again.predict_proba(frame, "pour the juice into the glass"), p, atol=1e-6
    )
    blob = torch.load(path, weights_only=True)
    blob["format_version"] = 0
    torch.save(blob, path)
    with pytest.raises(FormatVersionError, match="version 0.*moe-demo train pouring"):
        VLMModel.load(path, rebuild_hint="moe-demo train pouring")


def test_gmr_save_load_roundtrip_and_format_version(tmp_path):
    rng = np.random.default_rng(0)
    demos = [{"p": rng.normal(size=(60, 2)), "f": rng.normal(size=(60, 3))} for _ in range(2)]
    spec = GMRSpec(inputs=("p",), outputs={"force": ("f",)}, n_components=2)
    ex = GMRExpert.fit({"s": demos}, {"s": spec}, alpha=1.5)
    path = tmp_path / "gmr.npz"
    save_gmr_expert(ex, path, provenance={"seed": 3})
    again = load_gmr_expert(path)
    o = Observation(0, "s", "", 0.5, {"p": np.ones(2), "f": np.ones(3)})
    assert again.step(o) == ex.step(o) and again.provenance == {"seed": 3}
    data = dict(np.load(path))
    version = f'"format_version": {GMR_FORMAT_VERSION}'  # the version in force, not a literal
    data["meta"] = np.array(str(data["meta"]).replace(version, '"format_version": 9'))
    with open(path, "wb") as fh:
        np.savez(fh, **data)
    with pytest.raises(FormatVersionError, match="version 9.*moe-demo train TASK"):
        load_gmr_expert(path)


COLOURS = {"red": (220, 40, 40), "green": (40, 200, 60), "blue": (50, 80, 230)}


def synthetic_frames(seed, n_eps, per_ep=6, size=64):
    """Caption names a ball colour. pre: that ball in the left half; effect: in the right half;
    unsatisfied: the ball has another colour. A grey square is a distractor, and the background
    colour changes per episode. The class needs both the caption and the image."""
    rng = np.random.default_rng(seed)
    frames, caps, labels, eps = [], [], [], []
    names = list(COLOURS)
    for e in range(n_eps):
        bg = rng.integers(150, 230, size=3)
        target = names[rng.integers(3)]
        for _ in range(per_ep):
            kind = int(rng.integers(3))
            colour = target if kind != 2 else [c for c in names if c != target][rng.integers(2)]
            right = kind == 1 or (kind == 2 and bool(rng.integers(2)))
            img = np.empty((size, size, 3), np.uint8)
            img[:] = bg
            sx, sy = rng.integers(4, size - 14, size=2)
            cv2.rectangle(img, (int(sx), int(sy)), (int(sx) + 10, int(sy) + 10), (90, 90, 90), -1)
            cx = rng.integers(size // 2 + 6, size - 6) if right else rng.integers(6, size // 2 - 6)
            cv2.circle(img, (int(cx), int(rng.integers(6, size - 6))), 5, COLOURS[colour], -1)
            frames.append(img)
            caps.append(f"move the {target} ball to the right")
            labels.append(kind)
            eps.append(e)
    return np.stack(frames), caps, np.array(labels), np.array(eps)


def test_vlm_learns_synthetic_frames():
    # 32 x 32 input (2 x 2 visual tokens) reaches >= 95 % in 30 epochs (~35 s on two quiet
    # cores); the default 64 x 64 model needs ~12 epochs of a larger set on the same task.
    # Bounded by epochs, not by wall time: a loaded machine must not change the outcome. One
    # training thread: with two the weights differ in their last digits and the noise frames
    # fell inside the feature density (OOD median 0.61) when this test ran alone.
    frames, caps, labels, eps = synthetic_frames(0, 200)
    cfg = VLMTrainConfig(
        img_size=32,
        epochs=30,
        patience=30,
        lr=3e-3,
        seed=0,
        progress=False,
        time_limit_s=None,
        num_threads=1,
    )
    model, report = train_vlm(frames, caps, labels, eps, cfg, provenance={"data": "synthetic"})
    assert report["val_acc"] >= 0.95, report["history"]
    assert report["stopped_by"] == "epochs" and report["epochs_run"] == 30
    # Held out by episode: no validation episode was trained on.
    assert report["n_val"] == 6 * len(report["val_episodes"])
    # A fresh set of frames from another seed, through the public predict path.
    f2, c2, l2, _ = synthetic_frames(1, 20)
    acc = (model.predict_proba_batch(f2, c2).argmax(1) == l2).mean()
    assert acc >= 0.95
    assert model.provenance["data"] == "synthetic"
    # Calibrated on the held-out episodes: a temperature, an ECE no worse, and frames unlike
    # any training frame (uniform noise) outside the feature density: beyond the 99th
    # percentile of held-out frames (ratio 1) and several times their median. How far beyond
    # moves with the weights' last digits, which the CPU's kernels set: 1.42 on an AMD EPYC
    # (10 % of the noise frames below 1), more than 1.5 on the machine before; 0.61 with two
    # training threads (hence one).
    cal = report["calibration"]
    assert cal["temperature"] == model.temperature > 0.0
    assert cal["ece_after"] <= cal["ece_before"] + 1e-9
    noise = np.random.default_rng(5).integers(0, 256, f2.shape, dtype=np.uint8)
    inside = model.ood_ratio_batch(f2, c2)
    outside = model.ood_ratio_batch(noise, c2)
    assert np.median(inside) < 0.5 and np.median(outside) > max(1.0, 4 * np.median(inside))


def test_a_calibrated_vlm_file_keeps_its_temperature_and_density(tmp_path):
    from detectors.calibration import FeatureDensity

    model = random_vlm()
    d = int(model.net.head[0].normalized_shape[0])  # the head's input width
    rng = np.random.default_rng(0)
    model.density = FeatureDensity(rng.normal(size=(3, d)), np.eye(d), 40.0)
    model.temperature = 1.7
    frame = rng.integers(0, 256, (80, 80, 3), dtype=np.uint8)
    probs, ood = model.predict(frame, "pour the juice into the glass")
    model.save(tmp_path / "vlm.pt")
    again = VLMModel.load(tmp_path / "vlm.pt")
    assert again.temperature == 1.7
    p2, ood2 = again.predict(frame, "pour the juice into the glass")
    np.testing.assert_allclose(p2, probs, atol=1e-6)
    assert ood2 == pytest.approx(ood)
    # The temperature spreads the probabilities and keeps the verdict.
    model.temperature = 1.0
    sharp = model.predict_proba(frame, "pour the juice into the glass")
    assert sharp.argmax() == probs.argmax() and sharp.max() >= probs.max()


class OODModel(FakeModel):
    ood_band = (1.0, 2.0)

    def __init__(self, ood):
        super().__init__()
        self.ood = ood

    def predict(self, frame, description):
        return self.probs, self.ood


@pytest.mark.parametrize(("ood", "weight"), [(0.5, 1.0), (1.5, 0.5), (3.0, 0.0)])
def test_the_vlm_expert_gives_up_its_confidence_on_unfamiliar_frames(ood, weight):
    expert = VLMExpert(OODModel(ood), {"pour": G})
    expert.reset("pour")
    frame = np.zeros((64, 64, 3), np.uint8)
    obs = Observation(t=0.0, skill="pour", description="d", progress=0.1, features={}, frame=frame)
    out = expert.step(obs)
    assert out.details["ood"] == ood and out.details["raw_confidence"] == pytest.approx(0.5)
    assert out.confidence == pytest.approx(0.5 * weight)


class SequenceOODModel(OODModel):
    """A stand-in whose frames' OOD ratios come from a list, one per call."""

    def __init__(self, ratios):
        super().__init__(None)
        self.ratios = list(ratios)

    def predict(self, frame, description):
        return self.probs, self.ratios.pop(0)


def _frames_of(expert, n, skill="pour"):
    frame = np.zeros((64, 64, 3), np.uint8)
    return [
        expert.step(
            Observation(
                t=0.1 * i, skill=skill, description="d", progress=0.1, features={}, frame=frame
            )
        )
        for i in range(n)
    ]


def test_an_unfamiliar_scene_takes_the_vlms_weight_though_one_frame_looks_familiar():
    # A moved camera: the skill's frames so far at 1.6 and 1.7, then one at 1.0 (the frame
    # alone would keep its whole confidence). The scene's median, 1.6, leaves 40 % of it.
    expert = VLMExpert(SequenceOODModel([1.6, 1.7, 1.0]), {"pour": G})
    expert.reset("pour")
    out = _frames_of(expert, 3)[-1]
    assert out.details["ood"] == 1.0 and out.details["ood_scene"] == pytest.approx(1.6)
    assert out.confidence == pytest.approx(0.5 * 0.4)


def test_one_odd_frame_in_a_familiar_scene_is_judged_by_its_own_ratio():
    # An anomaly's own frame may be unusual: the scene's median stays at 0.3, the frame's 1.8
    # sets the weight (0.2), and the next familiar frame has its whole confidence again.
    expert = VLMExpert(SequenceOODModel([0.2, 0.3, 1.8, 0.3]), {"pour": G})
    expert.reset("pour")
    outs = _frames_of(expert, 4)
    assert outs[2].details["ood_scene"] == pytest.approx(0.3)
    assert outs[2].confidence == pytest.approx(0.5 * 0.2)
    assert outs[3].confidence == pytest.approx(0.5)


def test_the_scene_ratio_starts_afresh_with_each_skill_execution():
    expert = VLMExpert(SequenceOODModel([1.8, 1.8, 0.4]), {"pour": G})
    expert.reset("pour")
    _frames_of(expert, 2)
    expert.reset("pour")  # a retry: a new execution, perhaps from another camera view
    out = _frames_of(expert, 1)[0]
    assert out.details["ood_scene"] == pytest.approx(0.4) and out.confidence == pytest.approx(0.5)


def test_vlm_training_says_when_its_wall_time_limit_ended_it():
    # A limit far below one epoch's time: training stops after its first epoch and says why,
    # since such weights depend on how busy the machine was.
    frames, caps, labels, eps = synthetic_frames(0, 20)
    cfg = VLMTrainConfig(img_size=32, epochs=5, seed=0, progress=False, time_limit_s=1e-6)
    _, report = train_vlm(frames, caps, labels, eps, cfg)
    assert report["stopped_by"] == "time_limit" and report["epochs_run"] == 1


def test_text_dropout_replaces_whole_descriptions_by_unknown_words_and_keeps_the_padding():
    from detectors.vlm_train import drop_text

    tokens = torch.tensor([[5, 7, 3, 0, 0]] * 2000)  # three words, two pads
    gen = torch.Generator().manual_seed(0)
    out = drop_text(tokens, 0.3, gen)
    dropped = (out[:, :3] == 1).all(dim=1)
    kept = (out[:, :3] == tokens[:, :3]).all(dim=1)
    assert bool((dropped | kept).all())  # a row is dropped whole or not at all
    assert 0.27 < float(dropped.float().mean()) < 0.33  # the configured share of 0.3
    assert bool((out[:, 3:] == 0).all())  # padding stays
    assert drop_text(tokens, 0.0, gen) is tokens  # 0 draws nothing


def test_inference_encoders_equal_the_modules_bit_for_bit():
    """The VLM's encoders skip the modules' per-call checks in inference: the fused
    op they call must give what ``encoder(x)`` gives, and training must go through the module."""
    from detectors.vlm_model import ConditionNet

    torch.manual_seed(0)
    net = ConditionNet(vocab_size=20, max_text_len=6, img_size=64, state_layers=2).eval()
    images, tokens = torch.randn(3, 3, 64, 64), torch.randint(1, 20, (3, 6))
    with torch.inference_mode():
        fast = net(images, tokens)
        x = torch.randn(2, 17, 48)
        for encoder, runner in (
            (net.state_enc, net._state_enc_fast),
            (net.cond_enc, net._cond_enc_fast),
        ):
            assert runner._fused(x)
            assert torch.equal(runner(x), encoder(x))
        # A hook makes both the module and the runner give up the fused op: the slow path
        handle = net.state_enc.layers[0].register_forward_hook(lambda *a: None)
        assert not net._state_enc_fast._fused(x)
        slow = net(images, tokens)
        handle.remove()
    torch.testing.assert_close(fast, slow)  # the same function, computed another way
    net.train()
    assert not net._state_enc_fast._fused(x)


def _module_hidden_and_logits(net, images, text):
    """The features and logits as the modules compute them, every submodule called: what the
    inference path (direct forward calls, the text's parts kept per description) must equal."""
    v = net.patch_norm(net.stem(images).flatten(2).transpose(1, 2)) + net.vis_pos
    b = v.shape[0]
    v = net.state_enc(torch.cat([net.state_cls.expand(b, -1, -1), v], dim=1))
    seq = torch.cat(
        [
            (net.cond_cls + net.type_emb[0]).expand(b, -1, -1),
            (text + net.type_emb[1]).unsqueeze(1),
            v + net.type_emb[2],
        ],
        dim=1,
    )
    out = net.cond_enc(seq)
    hidden = torch.cat([out[:, 0], net.out_norm(out[:, 2]) * net.out_norm(text)], dim=-1)
    return hidden, net.head(hidden)


def test_vlm_inference_equals_the_modules_bit_for_bit():
    """Per-frame inference calls the stem's, the norms' and the head's forward
    directly, keeps each description's text terms and casts the frame in one pass: the
    probabilities and OOD ratio must be the modules' bit for bit, with and without a hook,
    and the frame's tensor the element-wise float32 normalisation of the resized frame."""
    from detectors.calibration import FeatureDensity, softmax

    model = random_vlm()
    net = model.net
    rng = np.random.default_rng(0)
    # Non-trivial batch-norm statistics, as trained weights have
    for bn in (m for m in net.stem if isinstance(m, torch.nn.BatchNorm2d)):
        bn.running_mean.uniform_(-0.5, 0.5)
        bn.running_var.uniform_(0.5, 2.0)
    d = int(net.head[0].normalized_shape[0])
    model.density = FeatureDensity(rng.normal(size=(3, d)), np.eye(d) * 0.3, 40.0)
    model.temperature = 1.3
    frames = rng.integers(0, 256, (4, 80, 80, 3), dtype=np.uint8)
    descriptions = ["pour the juice into the glass", "grasp the bottle"]
    description = descriptions[0]

    # The input: the frame resized, then (x * scale) + shift in float32, channels first
    small = cv2.resize(frames[0], (64, 64), interpolation=cv2.INTER_AREA)
    expected = small.transpose(2, 0, 1)[None].astype(np.float32)
    expected = expected * model._scale_chw + model._shift_chw
    assert np.array_equal(model.to_tensor(frames[0]).numpy(), expected)
    assert np.array_equal(model.to_tensor(frames[:1]).numpy(), expected)

    def reference(frame, description=description):
        with torch.inference_mode():
            text = net.encode_text(model.tokens([description]))
            hidden, logits = _module_hidden_and_logits(net, model.to_tensor(frame), text)
        probs = softmax(logits.numpy(), model.temperature)[0]
        return probs, float(model.density.ratio(hidden.numpy())[0])

    assert net._direct_calls.ready()
    for i, frame in enumerate(frames):  # each description's parts made once, then kept
        probs, ood = model.predict(frame, descriptions[i % 2])
        want_probs, want_ood = reference(frame, descriptions[i % 2])
        assert np.array_equal(probs, want_probs) and ood == want_ood
    # The batch path (several descriptions' parts made per batch) gives the modules' features
    with torch.inference_mode():
        x, text = model.to_tensor(frames), net.encode_text(model.tokens([description] * 4))
        hidden, logits = net.hidden_and_logits(x, text)
        want_hidden, want_logits = _module_hidden_and_logits(net, x, text)
    assert torch.equal(hidden, want_hidden) and torch.equal(logits, want_logits)

    # A hook on any of the directly called modules sends every call through the modules
    calls = []
    handle = net.head[1].register_forward_hook(lambda *a: calls.append(1))
    assert not net._direct_calls.ready()
    probs, ood = model.predict(frames[1], description)
    handle.remove()
    assert calls == [1] and net._direct_calls.ready()
    want_probs, want_ood = reference(frames[1])
    assert np.array_equal(probs, want_probs) and ood == want_ood


def test_inference_encoders_use_replaced_parameters():
    """The encoders' fused path reads the parameters from the modules at every call: a
    parameter replaced after the network was built (``load_state_dict(assign=True)``, a new
    ``nn.Parameter``) is the one it uses, as the module does."""
    from detectors.vlm_model import ConditionNet

    torch.manual_seed(0)
    net = ConditionNet(vocab_size=20, max_text_len=6, img_size=64).eval()
    layer = net.state_enc.layers[0]
    x = torch.randn(2, 17, 48)
    with torch.inference_mode():
        before = net._state_enc_fast(x)
    layer.linear2.weight = torch.nn.Parameter(torch.randn_like(layer.linear2.weight))
    state = {
        k: torch.randn_like(v) if k.endswith("norm1.bias") else v.clone()
        for k, v in net.state_dict().items()
    }
    net.load_state_dict(state, assign=True)
    with torch.inference_mode():
        after = net._state_enc_fast(x)
        assert net._state_enc_fast._fused(x)
        assert torch.equal(after, net.state_enc(x))
    assert not torch.equal(after, before)


def test_training_through_the_direct_calls_equals_the_modules():
    """In training the directly computed layers give the modules' outputs, batch-norm
    statistics and gradients bit for bit (training batch norm goes through its forward)."""
    import copy

    model = random_vlm()
    direct, modules = model.net.train(), copy.deepcopy(model.net).train()
    modules.stem[0].register_forward_hook(lambda *a: None)  # every call through the modules
    assert direct._direct_calls.ready() and not modules._direct_calls.ready()
    torch.manual_seed(1)
    images, tokens = torch.randn(4, 3, 64, 64), torch.randint(1, 8, (4, 6))
    out = {}
    for name, net in (("direct", direct), ("modules", modules)):
        logits = net(images, tokens)
        logits.square().sum().backward()
        out[name] = logits, net.stem[1].running_var.clone(), net.stem[0].weight.grad.clone()
    for a, b in zip(out["direct"], out["modules"], strict=True):
        assert torch.equal(a, b)


def test_the_verdict_probability_is_eq_6_without_the_transition_halving():
    names = ("pre", "effect", "unsatisfied")
    both = frozenset({"pre", "effect"})
    sure = [0.98, 0.01, 0.01]
    # A sure "normal" in a two-state interval: eq. 6 says 0.49, its probability of being right
    # is the mass inside g.
    assert vlm_decision(sure, both, names) == (False, pytest.approx(0.49))
    assert verdict_probability(sure, both, names) == pytest.approx(0.99)
    # One expected state: the two agree.
    assert verdict_probability(sure, frozenset({"pre"}), names) == pytest.approx(0.98)
    # An anomaly verdict: eq. 7's mass outside g, unchanged.
    odd = [0.1, 0.1, 0.8]
    assert verdict_probability(odd, both, names) == vlm_decision(odd, both, names)[1]


def test_a_calibrated_classifier_gives_a_calibrated_verdict_probability_not_eq_6():
    """Frames whose label is drawn from the classifier's own probabilities (a calibrated
    classifier): the verdict's probability is calibrated, eq. 6's halved confidence is not."""
    from detectors.calibration import expected_calibration_error

    rng = np.random.default_rng(3)
    names = ("pre", "effect", "unsatisfied")
    both = frozenset({"pre", "effect"})
    probs = rng.dirichlet([0.3, 0.3, 0.3], 4000)
    labels = [rng.choice(3, p=p) for p in probs]
    right = np.array(
        [
            vlm_decision(p, both, names)[0] == (names[y] not in both)
            for p, y in zip(probs, labels, strict=True)
        ]
    )
    eq6 = np.array([vlm_decision(p, both, names)[1] for p in probs])
    verdict = np.array([verdict_probability(p, both, names) for p in probs])
    assert expected_calibration_error(verdict, right) < 0.03
    assert expected_calibration_error(eq6, right) > 0.2


def test_the_expert_reports_how_much_of_the_description_it_can_read_and_warns_once():
    import warnings

    from detectors.vlm import known_word_share

    model = random_vlm()
    expert = VLMExpert(model, {"pour": [(0.0, 1.0, {"pre", "effect"})]})
    frame = np.zeros((64, 64, 3), np.uint8)
    expert.reset("pour")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the trained wording: no warning
        known = expert.step(
            Observation(0.0, "pour", "pour the juice into the glass", 0.1, {}, frame)
        )
    assert known.details["known_words"] == 1.0
    own = "tip my carafe until the tumbler is full"  # 1 of 8 words known ("the")
    assert known_word_share(model, own) == pytest.approx(1 / 8)
    with pytest.warns(UserWarning, match="88 % of the words .* are unknown"):
        out = expert.step(Observation(0.1, "pour", own, 0.2, {}, frame))
    assert out.details["known_words"] == pytest.approx(1 / 8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per description
        expert.step(Observation(0.2, "pour", own, 0.3, {}, frame))
    assert math.isnan(known_word_share(object(), own))  # a stand-in without a tokenizer


def test_a_description_the_model_cannot_read_leaves_the_decision_to_the_other_experts():
    import warnings

    model = random_vlm()
    expert = VLMExpert(model, {"pour": [(0.0, 1.0, {"pre"})]})
    frame = np.zeros((64, 64, 3), np.uint8)
    expert.reset("pour")
    trained = expert.step(Observation(0.0, "pour", "pour the juice into the glass", 0.1, {}, frame))
    assert trained.confidence == pytest.approx(trained.details["raw_confidence"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the unknown wording's warning
        own = expert.step(
            Observation(0.1, "pour", "tip my carafe until the tumbler is full", 0.2, {}, frame)
        )
        unread = expert.step(
            Observation(0.2, "pour", "tip my carafe till tumbler brims", 0.3, {}, frame)
        )
    # one word of eight known: an eighth of what eqs. 6-7 give
    assert own.confidence == pytest.approx(own.details["raw_confidence"] / 8)
    assert own.details["raw_confidence"] > 0.0
    assert unread.details["known_words"] == 0.0
    assert unread.confidence == 0.0  # no word known: no say in the fusion


def test_a_pixel_density_travels_with_the_vlm_file_and_takes_the_expert_s_weight(tmp_path):
    """A VLM file with a pixel density (detectors/pixel_density.py) gives the same ratios
    after loading; the frame's OOD ratio is the larger of the two densities', and a frame of
    another scene (noise where a smooth scene was taught) leaves the expert no confidence."""
    from detectors.calibration import FeatureDensity
    from detectors.pixel_density import PixelDensity

    model = random_vlm()
    d = int(model.net.head[0].normalized_shape[0])
    rng = np.random.default_rng(0)
    model.density = FeatureDensity(rng.normal(size=(3, d)), np.eye(d) * 1e-6, 40.0)
    taught = np.clip(rng.normal(120, 4, (60, 80, 80, 3)), 0, 255).astype(np.uint8)
    model.pixel_density = PixelDensity.fit(taught[:50], taught[50:], n_components=8)
    other = rng.integers(0, 256, (80, 80, 3), dtype=np.uint8)
    model.save(tmp_path / "vlm.pt")
    again = VLMModel.load(tmp_path / "vlm.pt")
    text = "pour the juice into the glass"
    _, features, pixels = again.predict_with_ood_parts(other, text)
    assert pixels == pytest.approx(model.pixel_density.ratio(other)[0]) and pixels > 10.0
    assert again.predict(other, text)[1] == pytest.approx(max(features, pixels))
    batch = again.ood_ratio_batch(np.stack([taught[55], other]), [text, text])
    assert batch[1] == pytest.approx(max(features, pixels))

    expert = VLMExpert(again, {"pour": G})
    expert.reset("pour")
    obs = Observation(t=0.0, skill="pour", description=text, progress=0.1, features={}, frame=other)
    out = expert.step(obs)
    assert out.details["ood_pixel"] == pytest.approx(pixels)
    assert out.details["ood"] == pytest.approx(max(features, pixels))
    assert out.confidence == 0.0 and out.details["raw_confidence"] > 0.0
