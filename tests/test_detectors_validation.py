"""No silent wrong answer on bad input: each bad input is refused with a clear error.

The models are small and synthetic (a pouring-like approach: progress -> position relative to
the glass in m and wrist force in N; an untrained 16 x 16 VLM), never the shipped files.
"""

import math
import re
import zipfile

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from detectors import (
    Decision,
    ExpectedStates,
    ExpertOutput,
    FormatVersionError,
    GMRExpert,
    GMRSpec,
    ModelFileError,
    Monitor,
    Observation,
    VLMExpert,
    VLMModel,
    load_gmr_expert,
    save_gmr_expert,
)
from detectors.bench import random_vlm

SKILL = "approach"
DESCRIPTION = "pour the juice into the glass"
ALPHA = 2.0  # C = 1 / (1 + e^-2) = 0.88 at epsilon = 0: what a NaN distance used to read as
G = ExpectedStates.from_table([(0.0, 0.5, {"pre"}), (0.5, 1.0, {"effect"})])
CAMERA_PERIOD = 0.1  # s, a 10 Hz camera
MONITOR_PERIOD = 0.05  # s, a 20 Hz monitor


def approach_demos(seed: int, n_eps: int = 4, t: int = 150) -> list[dict[str, np.ndarray]]:
    """The TCP moves 10 cm towards the glass and 10 cm down while the force grows to -2 N."""
    rng = np.random.default_rng(seed)
    eps = []
    for _ in range(n_eps):
        s = np.linspace(0.0, 1.0, t)[:, None]
        pos_rel = np.hstack([0.1 * s, np.full_like(s, -0.07), 0.33 - 0.1 * s])
        force = np.hstack([0.0 * s, 0.0 * s, -2.0 * s])
        eps.append(
            {
                "progress": s + rng.normal(0.0, 0.005, s.shape),
                "pos_rel": pos_rel + rng.normal(0.0, 0.002, pos_rel.shape),  # 2 mm
                "force": force + rng.normal(0.0, 0.2, force.shape),  # 0.2 N
            }
        )
    return eps


SPEC = GMRSpec(
    inputs=("progress",),
    outputs={"distance": ("pos_rel",), "force": ("force",)},
    n_components=3,
    noise={"progress": 0.01, "pos_rel": 0.005, "force": 0.5},
)


@pytest.fixture(scope="module")
def gmr() -> GMRExpert:
    return GMRExpert.fit({SKILL: approach_demos(0)}, {SKILL: SPEC}, alpha=ALPHA, seed=0)


@pytest.fixture(scope="module")
def vlm_model() -> VLMModel:
    return random_vlm(img_size=16, seed=0)


def nominal_features(progress: float = 0.5) -> dict[str, np.ndarray]:
    """Features on the demonstrated path at ``progress``."""
    return {
        "progress": np.array([progress]),
        "pos_rel": np.array([0.1 * progress, -0.07, 0.33 - 0.1 * progress]),
        "force": np.array([0.0, 0.0, -2.0 * progress]),
    }


def obs(features, t=0.0, progress=0.5, frame=None, skill=SKILL) -> Observation:
    return Observation(t, skill, DESCRIPTION, progress, features, frame)


# --------------------------------------------------------------------------- GMR features
def test_nominal_tick_is_judged_normal(gmr):
    out = gmr.step(obs(nominal_features()))
    assert not out.anomaly and out.confidence > 0.5


def test_groups_of_the_wrong_sizes_with_the_right_total_are_refused(gmr):
    # 4 + 2 = 3 + 3 values: the concatenation alone looked right.
    f = nominal_features()
    f["pos_rel"], f["force"] = np.array([0.05, -0.07, 0.28, 0.0]), np.array([0.0, -1.0])
    with pytest.raises(ValueError, match=r"'pos_rel': expected shape \(3,\), got \(4,\)"):
        gmr.step(obs(f))


def test_empty_group_is_refused_even_if_another_holds_its_values(gmr):
    f = nominal_features()
    f["pos_rel"], f["force"] = np.zeros(0), np.array([0.05, -0.07, 0.28, 0.0, 0.0, -1.0])
    with pytest.raises(ValueError, match=r"'pos_rel': expected shape \(3,\), got \(0,\)"):
        gmr.step(obs(f))


@pytest.mark.parametrize("group", ["progress", "pos_rel", "force"])
def test_overflowing_feature_is_refused_not_read_as_normal(gmr, group):
    # 1e200 squared overflows float64: the distance came out NaN and read as normal, C = 0.88.
    f = nominal_features()
    f[group] = f[group].copy()
    f[group][0] = 1e200
    with np.errstate(all="ignore"), pytest.raises(ValueError, match="non-finite result"):
        gmr.step(obs(f))


@pytest.mark.parametrize("magnitude", [1e3, 1e10, 1e100, 1e150, 1e300])
def test_huge_progress_is_an_anomaly_or_an_error_never_normal(gmr, magnitude):
    # Progress far outside [0, 1] is meaningless for the model; float64 either still resolves
    # it (an anomaly) or breaks down (refused). The old code read some as normal or divided by 0.
    f = nominal_features()
    f["progress"] = np.array([magnitude])
    with np.errstate(all="ignore"):
        try:
            out = gmr.step(obs(f))
        except ValueError as err:
            assert "non-finite result" in str(err) and "physical size" in str(err)
        else:
            assert out.anomaly and math.isfinite(out.confidence)


def test_misspelt_feature_key_is_an_error_naming_missing_and_given_keys(gmr):
    f = nominal_features()
    f["forse"] = f.pop("force")
    with pytest.raises(
        ValueError,
        match=r"feature groups \['force'\] missing; the observation has "
        r"\['forse', 'pos_rel', 'progress'\]",
    ):
        gmr.step(obs(f))


def test_expert_built_to_abstain_abstains_on_a_missing_group(gmr):
    lenient = GMRExpert(gmr.models, alpha=ALPHA, missing="abstain")
    f = nominal_features()
    del f["force"]
    out = lenient.step(obs(f))
    assert out.confidence == 0.0 and out.details["abstained"] == 1.0
    with pytest.raises(ValueError, match=r"missing must be one of \['error', 'abstain'\]"):
        GMRExpert(gmr.models, alpha=ALPHA, missing="ignore")


def test_non_numeric_group_is_refused(gmr):
    f = nominal_features()
    f["force"] = np.array([0.0, 0.0, -1.0 + 0.5j])
    with pytest.raises(ValueError, match="'force' contains NaN, inf or non-numbers"):
        gmr.step(obs(f))


def test_monitor_refuses_an_expert_confidence_outside_0_1():
    class Broken:
        name = "broken"

        def reset(self, skill):
            pass

        def step(self, obs):
            return ExpertOutput(anomaly=False, confidence=math.nan)

    with pytest.raises(ValueError, match=r"'broken' returned confidence nan; expected .* \[0, 1\]"):
        Monitor({"broken": Broken()}).step(obs(nominal_features()))


def test_an_off_course_group_the_observation_lacks_is_refused(gmr):
    # "pos_rl" would leave the pose judged against the course without a word.
    monitor = Monitor({"gmr": gmr})
    monitor.reset(SKILL)
    f = nominal_features()
    waiting = Observation(0.0, SKILL, DESCRIPTION, 0.5, f, None, ("pos_rel",))
    assert not monitor.step(waiting).raw
    with pytest.raises(ValueError, match=r"off_course names feature groups \['pos_rl'\]"):
        monitor.step(Observation(0.0, SKILL, DESCRIPTION, 0.5, f, None, ("pos_rl",)))
    with pytest.raises(ValueError, match="'off_course' must be a tuple of feature group names"):
        monitor.step(Observation(0.0, SKILL, DESCRIPTION, 0.5, f, None, "pos_rel"))


def test_a_base_pose_that_is_not_a_position_and_a_unit_quaternion_is_refused(gmr):
    monitor = Monitor({"gmr": gmr})
    position, quaternion = np.array([0.4, 0.0, 0.3]), np.array([1.0, 0.0, 0.0, 0.0])
    assert isinstance(monitor.step(_tick(1.0, tcp_pose_base=(position, quaternion))), Decision)
    for bad in [
        (position,),
        (position[:2], quaternion),
        (position, 2.0 * quaternion),
        (np.array([np.nan, 0.0, 0.3]), quaternion),
    ]:
        with pytest.raises(ValueError, match=r"tcp_pose_base must be None or \(position"):
            monitor.step(_tick(1.02, tcp_pose_base=bad))


# ------------------------------------------------------------------------------ VLM frames
def test_frame_smaller_than_the_model_input_is_refused(vlm_model):
    ex = VLMExpert(vlm_model, {SKILL: G})
    with pytest.raises(ValueError, match=r"1 x 1 pixels is smaller than the model's 16 x 16"):
        ex.step(obs({}, frame=np.zeros((1, 1, 3), np.uint8)))
    with pytest.raises(ValueError, match=r"15 x 32 pixels is smaller"):
        ex.step(obs({}, frame=np.zeros((15, 32, 3), np.uint8)))
    assert ex.step(obs({}, frame=np.zeros((16, 16, 3), np.uint8))).confidence > 0.0


class FixedModel:
    """A classifier that always says "pre" with 0.8 (no image size: accepts any frame)."""

    class_names = ("pre", "effect", "unsatisfied")

    def predict_proba(self, frame, description):
        return np.array([0.8, 0.1, 0.1])


def _camera_stops(ex: VLMExpert, n_ticks: int) -> list[ExpertOutput]:
    """One frame at t = 0, then ``n_ticks`` monitor ticks without a frame."""
    outs = [ex.step(obs({}, t=0.0, progress=0.1, frame=np.zeros((8, 8, 3), np.uint8)))]
    outs += [ex.step(obs({}, t=i * MONITOR_PERIOD, progress=0.1)) for i in range(1, n_ticks + 1)]
    return outs


def test_without_max_frame_age_the_last_output_holds_for_ever():
    outs = _camera_stops(VLMExpert(FixedModel(), {SKILL: G}), 1000)
    assert all(o is outs[0] for o in outs)  # 50 s later still the same verdict (old behaviour)


def test_frame_older_than_max_frame_age_makes_the_vlm_abstain_as_stale():
    max_age = 3 * CAMERA_PERIOD
    outs = _camera_stops(VLMExpert(FixedModel(), {SKILL: G}, max_frame_age=max_age), 1000)
    times = np.arange(len(outs)) * MONITOR_PERIOD
    held = [o is outs[0] for o in outs]
    # Held while the frame is at most 0.3 s old, stale from then on, for the 50 s.
    np.testing.assert_array_equal(held, times <= max_age + 1e-9)
    late = outs[-1]
    assert late.stale and late.confidence == 0.0 and late.details["stale"] == 1.0
    assert late.details["input_age_s"] == pytest.approx(50.0)


def test_decision_lists_the_stale_expert_and_a_new_frame_clears_it(gmr):
    vlm = VLMExpert(FixedModel(), {SKILL: G}, max_frame_age=3 * CAMERA_PERIOD)
    mon = Monitor({"vlm": vlm, "gmr": gmr})
    frame = np.zeros((8, 8, 3), np.uint8)
    first = mon.step(obs(nominal_features(0.1), t=0.0, progress=0.1, frame=frame))
    assert first.stale == ()
    late = mon.step(obs(nominal_features(0.1), t=1.0, progress=0.1))
    assert late.stale == ("vlm",) and late.expert == "gmr"  # the GMR decides meanwhile
    again = mon.step(obs(nominal_features(0.1), t=1.05, progress=0.1, frame=frame))
    assert again.stale == () and not again.experts["vlm"].stale


def test_a_camera_that_never_sends_a_frame_is_stale_too():
    ex = VLMExpert(FixedModel(), {SKILL: G}, max_frame_age=0.3)
    assert not ex.step(obs({}, t=2.0)).stale  # the skill starts: no frame yet, abstain
    assert ex.step(obs({}, t=2.35)).stale


def test_max_frame_age_must_be_positive_and_time_must_not_run_back():
    with pytest.raises(ValueError, match="max_frame_age must be a positive number"):
        VLMExpert(FixedModel(), {SKILL: G}, max_frame_age=0.0)
    ex = VLMExpert(FixedModel(), {SKILL: G}, max_frame_age=0.3)
    ex.step(obs({}, t=1.0, frame=np.zeros((8, 8, 3), np.uint8)))
    with pytest.raises(ValueError, match="before the latest frame"):
        ex.step(obs({}, t=0.5))


# ------------------------------------------------------------------------------ GMR files
HINT = "moe-demo train pouring"


@pytest.fixture
def gmr_file(gmr, tmp_path):
    path = tmp_path / "gmr.npz"
    save_gmr_expert(gmr, path, provenance={"seed": 0})
    return path


def _flip(path, n=64, at=0.5):
    """Invert ``n`` bytes from the given fraction of the file on."""
    raw = bytearray(path.read_bytes())
    start = int(len(raw) * at)
    raw[start : start + n] = bytes(b ^ 0xFF for b in raw[start : start + n])
    path.write_bytes(bytes(raw))


def test_gmr_file_round_trips_with_its_checksum(gmr, gmr_file):
    again = load_gmr_expert(gmr_file, rebuild_hint=HINT)
    o = obs(nominal_features())
    assert again.step(o) == gmr.step(o) and again.provenance == {"seed": 0}


def test_missing_gmr_file_says_it_does_not_exist(tmp_path):
    with pytest.raises(ModelFileError, match=r"GMR model file does not exist; build it with `m"):
        load_gmr_expert(tmp_path / "gmr.npz", rebuild_hint=HINT)


@pytest.mark.parametrize(
    "damage",
    [
        lambda p: p.write_bytes(b""),  # empty: was EOFError
        lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),  # was BadZipFile
        _flip,  # 64 bytes inverted mid-file: was BadZipFile
    ],
    ids=["empty", "truncated", "bit-flipped"],
)
def test_damaged_gmr_file_gives_the_project_error_with_the_rebuild_command(gmr_file, damage):
    damage(gmr_file)
    with pytest.raises(ModelFileError, match=f"(unreadable|corrupted).*`{HINT}`"):
        load_gmr_expert(gmr_file, rebuild_hint=HINT)


def test_gmr_file_missing_an_array_names_it(gmr_file):
    data = dict(np.load(gmr_file))
    del data["s0_means"]  # was KeyError
    with open(gmr_file, "wb") as fh:
        np.savez(fh, **data)
    with pytest.raises(ModelFileError, match=r"arrays \['s0_means'\] are missing.*rebuild"):
        load_gmr_expert(gmr_file, rebuild_hint=HINT)


def test_gmr_file_with_a_changed_value_fails_its_checksum(gmr_file):
    # A well-formed archive (valid zip CRCs) whose threshold grew 10 %: only the checksum sees it.
    data = dict(np.load(gmr_file))
    data["s0_d_max"] = data["s0_d_max"] * 1.1
    with open(gmr_file, "wb") as fh:
        np.savez(fh, **data)
    with pytest.raises(ModelFileError, match=f"corrupted: the SHA-256 of its contents.*`{HINT}`"):
        load_gmr_expert(gmr_file, rebuild_hint=HINT)


def test_version_1_gmr_file_is_refused_with_the_rebuild_command(gmr_file):
    data = dict(np.load(gmr_file))
    data["meta"] = np.array(str(data["meta"]).replace('"format_version": 2', '"format_version": 1'))
    with open(gmr_file, "wb") as fh:
        np.savez(fh, **data)
    with pytest.raises(
        FormatVersionError, match=f"version 1, this code reads .* version 2.*{HINT}"
    ):
        load_gmr_expert(gmr_file, rebuild_hint=HINT)


def test_model_file_error_is_a_format_version_error_and_a_value_error():
    assert issubclass(ModelFileError, FormatVersionError) and issubclass(ModelFileError, ValueError)


# ------------------------------------------------------------------------------ VLM files
@pytest.fixture
def vlm_file(vlm_model, tmp_path):
    path = tmp_path / "vlm.pt"
    vlm_model.save(path)
    return path


def test_vlm_file_with_64_bytes_flipped_mid_file_is_refused_as_corrupted(vlm_file):
    _flip(vlm_file)
    torch.load(vlm_file, weights_only=True)  # torch itself reads it without complaint
    with pytest.raises(ModelFileError, match=f"VLM weights file is corrupted: the SHA-256.*{HINT}"):
        VLMModel.load(vlm_file, rebuild_hint=HINT)


@pytest.mark.parametrize(
    "damage",
    [lambda p: p.write_bytes(b""), lambda p: p.write_bytes(p.read_bytes()[:1000])],
    ids=["empty", "truncated"],
)
def test_damaged_vlm_file_gives_the_project_error(vlm_file, damage):
    damage(vlm_file)
    with pytest.raises(ModelFileError, match=f"VLM weights file is unreadable.*`{HINT}`"):
        VLMModel.load(vlm_file, rebuild_hint=HINT)


def test_missing_vlm_file_says_it_does_not_exist(tmp_path):
    with pytest.raises(
        ModelFileError, match=f"VLM weights file does not exist; build it with `{HINT}`"
    ):
        VLMModel.load(tmp_path / "vlm.pt", rebuild_hint=HINT)


def test_vlm_file_round_trips_bit_identically(vlm_model, vlm_file):
    again = VLMModel.load(vlm_file)
    for name, t in vlm_model.net.state_dict().items():
        assert torch.equal(t, again.net.state_dict()[name]), name


def test_truncated_npz_raised_bad_zip_file_before(gmr_file):
    # What the old reader saw: make sure the new error is raised from it (chained), not lost.
    gmr_file.write_bytes(gmr_file.read_bytes()[:100])
    with pytest.raises(ModelFileError) as info:
        load_gmr_expert(gmr_file)
    assert isinstance(info.value.__cause__, (zipfile.BadZipFile, EOFError, ValueError, OSError))


# ------------------------------------------------- property: Monitor.step on any observation
# Observations are mostly well formed, with a few faults each, so that both the refusals and the
# decisions on valid input are exercised (about half of the ticks reach a decision).
GROUP_DIMS = {"progress": 1, "pos_rel": 3, "force": 3}
EXTREMES = [0.0, -0.0, 1e-300, 1e150, -1e150, 1e200, 1e300, -1e308, math.inf, -math.inf, math.nan]
physical = st.floats(-1.0, 1.0)  # m, N, progress: the size of the demonstrations
values = st.one_of(physical, physical, physical, st.sampled_from(EXTREMES), st.floats(width=64))
dtypes = st.sampled_from([np.float64, np.float32, np.float16, np.int64, np.uint8, bool, complex])


def often(common, rare, n_common: int = 9):
    """``common`` in about n_common of n_common + 1 draws, else ``rare``."""
    return st.sampled_from([True] * n_common + [False]).flatmap(lambda c: common if c else rare)


@st.composite
def feature_value(draw, dim: int):
    """A feature group: mostly the right shape as float64, else any shape, dtype or a list."""
    kind = draw(st.sampled_from(["right"] * 12 + ["shape", "dtype", "list"]))
    if kind == "right":
        return draw(hnp.arrays(np.float64, (dim,), elements=often(physical, values, 4)))
    if kind == "shape":
        shape = draw(hnp.array_shapes(min_dims=0, max_dims=2, min_side=0, max_side=5))
        return draw(hnp.arrays(np.float64, shape, elements=values))
    if kind == "dtype":
        return draw(hnp.arrays(draw(dtypes), (dim,)))
    return draw(st.lists(values, min_size=0, max_size=4))


@st.composite
def features(draw):
    """The model's groups, now and then dropped or misspelt, sometimes with stray ones; half
    of the time on the demonstrated path (within 1 cm and 0.5 N), so some ticks are normal."""
    on_path = nominal_features(draw(st.floats(0.0, 1.0))) if draw(st.booleans()) else None
    out = {}
    for group, dim in GROUP_DIMS.items():
        fate = draw(st.sampled_from(["keep"] * 18 + ["drop", "misspell"]))
        if fate != "drop":
            name = group if fate == "keep" else group[:-1] + "x"
            if on_path is not None and draw(often(st.just(True), st.just(False))):
                noise = draw(hnp.arrays(np.float64, (dim,), elements=st.floats(-0.01, 0.01)))
                out[name] = on_path[group] + noise
            else:
                out[name] = draw(feature_value(dim))
    for name in draw(st.lists(st.sampled_from(["torque", "rot_rel", "", "Force"]), max_size=2)):
        out[name] = draw(feature_value(3))
    return out


@st.composite
def frames(draw):
    kind = draw(st.sampled_from(["none"] * 4 + ["rgb"] * 4 + ["small", "float", "gray"]))
    if kind == "none":
        return None
    seed = draw(st.integers(0, 2**16))
    side = {"rgb": draw(st.integers(16, 24)), "small": draw(st.integers(1, 15))}.get(kind, 16)
    rng = np.random.default_rng(seed)
    if kind == "float":
        return rng.random((side, side, 3), dtype=np.float32)
    shape = (side, side) if kind == "gray" else (side, side, 3)
    return rng.integers(0, 256, shape, dtype=np.uint8)


@st.composite
def episodes(draw):
    """1-6 ticks, time mostly advancing by 0-0.5 s (so held VLM outputs can go stale)."""
    t, ticks = 0.0, []
    for _ in range(draw(st.integers(1, 6))):
        t += draw(often(st.floats(0.0, 0.5), st.sampled_from([-1.0, math.inf, math.nan])))
        progress = draw(often(st.floats(0.0, 1.0), st.sampled_from([-0.1, 1.5, math.nan, 1e200])))
        ticks.append(
            Observation(
                t=t,
                skill=draw(often(st.just(SKILL), st.just("pour"))),
                description=draw(st.sampled_from([DESCRIPTION, "", "grasp the bottle", "Üñï ?!"])),
                progress=progress,
                features=draw(features()),
                frame=draw(frames()),
            )
        )
    return ticks


def _finite_in_0_1(x: float) -> bool:
    return math.isfinite(x) and 0.0 <= x <= 1.0


@settings(
    max_examples=120,
    deadline=2000,  # ms per example of up to 6 ticks; a 16 x 16 VLM frame takes ~1 ms
    derandomize=True,  # the same examples on every run: reproducible in CI
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(ticks=episodes())
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy overflow on the huge values
def test_monitor_step_returns_a_finite_decision_or_raises_value_error(gmr, vlm_model, ticks):
    vlm = VLMExpert(vlm_model, {SKILL: G}, max_frame_age=3 * CAMERA_PERIOD)
    monitor = Monitor({"vlm": vlm, "gmr": gmr})
    accepted = []  # the stream's contract: what is accepted comes in time order
    for tick in ticks:
        try:
            decision = monitor.step(tick)
        except ValueError:
            continue  # refused, with a message: allowed; anything else fails the test
        accepted.append(tick.t)
        assert accepted == sorted(accepted)
        assert isinstance(decision, Decision)
        assert _finite_in_0_1(decision.confidence)
        assert set(decision.stale) <= set(decision.experts)
        for name, out in decision.experts.items():
            assert _finite_in_0_1(out.confidence), (name, out)
            assert all(math.isfinite(v) for v in out.details.values()), (name, out.details)


# ------------------------------------------------------------ the observation stream's contract
def _tick(time, progress=0.5, **changes):
    fields = {"t": time, "skill": SKILL, "description": DESCRIPTION, "progress": progress}
    fields["features"] = nominal_features(0.5)
    return Observation(**(fields | changes))


def test_ticks_come_in_time_order_within_an_execution(gmr):
    monitor = Monitor({"gmr": gmr})
    monitor.step(_tick(1.0))
    with pytest.raises(ValueError, match=r"t = 0.98 s is before the previous tick's 1.0 s"):
        monitor.step(_tick(0.98))
    monitor.step(_tick(1.02))  # the refused tick lost nothing: the stream goes on
    monitor.reset(SKILL)  # a new execution (a new episode) may start its clock again
    assert isinstance(monitor.step(_tick(0.0)), Decision)


@pytest.mark.parametrize(
    "field,value,said",
    [
        ("t", "1.0", "'t' must be a number of seconds, got str"),
        ("t", True, "'t' must be a number of seconds, got bool"),
        ("progress", None, "'progress' must be a number in [0, 1], got NoneType"),
        ("skill", 3, "'skill' must be a skill id (str), got int"),
        ("description", None, "'description' must be the skill's description (str)"),
        ("features", [np.zeros(3)], "'features' must be a mapping of feature group"),
        ("off_course", "pos_rel", "'off_course' must be a tuple of feature group names"),
    ],
)
def test_a_field_of_the_wrong_kind_is_refused_by_name(gmr, field, value, said):
    with pytest.raises(ValueError, match=re.escape(said)):
        Monitor({"gmr": gmr}).step(_tick(1.0, **{field: value}))


def test_a_stream_of_any_ticks_ends_in_value_errors_or_decisions_in_time_order(gmr):
    rng = np.random.default_rng(11)
    monitor = Monitor({"gmr": gmr})
    accepted = []
    for _ in range(200):
        t = float(rng.uniform(0.0, 10.0))
        try:
            monitor.step(_tick(t))
        except ValueError:
            continue
        accepted.append(t)
    assert accepted == sorted(accepted) and len(accepted) > 3
