"""GMR: oracle against the gmr package, thresholds, eqs. 4-5, bad input."""

import math

import numpy as np
import pytest

from detectors import GMRExpert, GMRSpec, Observation, fit_gmr
from detectors.gmr import GMRModel
from detectors.gmr_expert import gmr_confidence, paper_sigma


def _random_model(rng, k, di, outs):
    do = sum(outs.values())
    d = di + do
    a = rng.normal(size=(k, d, d))
    cov = a @ np.swapaxes(a, 1, 2) + 0.5 * np.eye(d)
    means, pri = rng.normal(size=(k, d)), rng.dirichlet(np.ones(k))
    spec = GMRSpec(inputs=("x",), outputs={m: (m,) for m in outs}, n_components=k)
    return GMRModel.from_gmm(spec, {"x": di, **outs}, pri, means, cov), (pri, means, cov)


@pytest.mark.parametrize(
    "k,di,outs", [(10, 6, {"f": 3}), (3, 4, {"f": 3, "d": 2}), (4, 2, {"f": 5})]
)
def test_conditional_matches_gmr_package(k, di, outs):
    gmr = pytest.importorskip("gmr")
    rng = np.random.default_rng(k + di)
    model, (pri, means, cov) = _random_model(rng, k, di, outs)
    ref = gmr.GMM(k, pri, means, cov)
    do = sum(outs.values())
    for _ in range(5):
        x, xo = rng.normal(size=di), rng.normal(size=do)
        mvn = ref.condition(np.arange(di), x).to_mvn()
        mean, c, _ = model.condition(x[None])
        np.testing.assert_allclose(mean[0], mvn.mean, atol=1e-9)
        np.testing.assert_allclose(c[0], mvn.covariance, atol=1e-9)
        # Fast single step: per-modality Mahalanobis with the modality's block.
        start, ref_d = 0, []
        for n in outs.values():
            s = slice(start, start + n)
            start += n
            e = xo[s] - mvn.mean[s]
            ref_d.append(math.sqrt(e @ np.linalg.solve(mvn.covariance[s, s], e)))
        np.testing.assert_allclose(model.step(x, xo).d_m, ref_d, atol=1e-9)


def _demos(rng, n_eps=3, t=200, noise=0.05):
    eps = []
    for _ in range(n_eps):
        s = np.linspace(0, 1, t)[:, None]
        pos = np.hstack([s, np.sin(3 * s), np.cos(2 * s)]) + rng.normal(0, 0.01, (t, 3))
        force = np.hstack([5 * s, -2 * s**2, np.ones_like(s)]) + rng.normal(0, noise, (t, 3))
        eps.append({"pos": pos, "force": force})
    return eps


SPEC = GMRSpec(inputs=("pos",), outputs={"force": ("force",)}, n_components=4)


def test_d_max_is_largest_training_distance_of_assigned_samples():
    rng = np.random.default_rng(0)
    demos = _demos(rng)
    model = fit_gmr(demos, SPEC, seed=0)
    x = np.vstack([e["pos"] for e in demos])
    y = np.vstack([e["force"] for e in demos])
    d, k = model.distances(x, y)
    for c in range(4):
        if (k == c).any():
            assert model.d_max_[c, 0] == pytest.approx(d[k == c, 0].max())
    # Every training sample is within its component's threshold: epsilon <= 1.
    assert (d[:, 0] / model.d_max_[k, 0] <= 1 + 1e-12).all()


def test_empty_component_falls_back_to_global_max():
    rng = np.random.default_rng(1)
    model, _ = _random_model(rng, 3, 2, {"f": 1})
    x = rng.normal(size=(50, 3))
    model.calibrate(x[:, :2], x[:, 2:])
    d, k = model.distances(x[:, :2], x[:, 2:])
    for c in range(3):
        if c in model.empty_components_:
            assert model.d_max_[c, 0] == pytest.approx(d[:, 0].max())


def test_fit_is_seeded():
    demos = _demos(np.random.default_rng(2))
    a, b = fit_gmr(demos, SPEC, seed=3), fit_gmr(demos, SPEC, seed=3)
    np.testing.assert_array_equal(a.means_, b.means_)


def test_paper_sigma_and_confidence_by_hand():
    assert paper_sigma(0.0) == 0.5
    assert paper_sigma(math.log(3)) == pytest.approx(0.25)  # 1 / (1 + 3)
    assert paper_sigma(-1000.0) == 1.0 and paper_sigma(1000.0) == 0.0
    # epsilon = 2, alpha = ln 3: anomaly, C = sigma(-ln 3) = 1 / (1 + 1/3) = 0.75.
    assert gmr_confidence(2.0, math.log(3)) == (True, pytest.approx(0.75))
    # epsilon = 0, alpha = ln 3: normal, C = sigma(-ln 3) = 0.75.
    assert gmr_confidence(0.0, math.log(3)) == (False, pytest.approx(0.75))
    assert gmr_confidence(1.0, 5.0) == (False, 0.5)  # the threshold itself is normal
    # The normal side's own scale (alpha_normal): epsilon = 0 at alpha_n = ln 9 gives
    # sigma(-ln 9) = 0.9, the anomaly side keeps alpha.
    assert gmr_confidence(0.0, LN3, alpha_normal=math.log(9)) == (False, pytest.approx(0.9))
    assert gmr_confidence(2.0, LN3, alpha_normal=math.log(9)) == (True, pytest.approx(0.75))


def test_an_expert_with_alpha_normal_is_more_confident_on_the_normal_side_only(tmp_path):
    from detectors import load_gmr_expert, save_gmr_expert

    paper = _expert()
    sided = GMRExpert(paper.models, alpha=LN3, alpha_normal=4.0)
    s = 0.5
    pos = np.array([s, np.sin(3 * s), np.cos(2 * s)])
    good, bad = np.array([2.5, -0.5, 1.0]), np.array([5.5, -0.5, 1.0])  # +3 N on x
    assert sided.step(_obs(pos, good)).confidence > paper.step(_obs(pos, good)).confidence
    assert sided.step(_obs(pos, bad)).confidence == paper.step(_obs(pos, bad)).confidence
    save_gmr_expert(sided, tmp_path / "gmr.npz")
    assert load_gmr_expert(tmp_path / "gmr.npz").alpha_normal == 4.0
    save_gmr_expert(paper, tmp_path / "paper.npz")
    assert load_gmr_expert(tmp_path / "paper.npz").alpha_normal is None
    with pytest.raises(ValueError, match="alpha_normal"):
        GMRExpert(paper.models, alpha=LN3, alpha_normal=-1.0)


LN3 = math.log(3)


def _expert(alpha=LN3):
    return GMRExpert.fit({"push": _demos(np.random.default_rng(4))}, {"push": SPEC}, alpha=alpha)


def _obs(pos, force, skill="push"):
    return Observation(0.0, skill, "push", 0.5, {"pos": pos, "force": force})


def test_expert_flags_force_deviation_and_reports_details():
    ex = _expert()
    s = 0.5
    pos = np.array([s, np.sin(3 * s), np.cos(2 * s)])
    good = ex.step(_obs(pos, np.array([2.5, -0.5, 1.0])))
    bad = ex.step(_obs(pos, np.array([2.5 + 3.0, -0.5, 1.0])))  # +3 N on x
    assert not good.anomaly and bad.anomaly
    eps = bad.details["force/epsilon"]
    assert eps == pytest.approx(bad.details["force/D_M"] / bad.details["force/D_max"])
    assert bad.confidence == pytest.approx(gmr_confidence(eps, ex.alpha)[1])
    assert 0 <= bad.details["k"] < 4


def test_any_modality_rule_and_confidence_choice():
    rng = np.random.default_rng(5)
    spec = GMRSpec(inputs=("pos",), outputs={"force": ("force",), "dist": ("d",)}, n_components=2)
    demos = []
    for _ in range(3):
        s = np.linspace(0, 1, 150)[:, None]
        demos.append(
            {
                "pos": s + rng.normal(0, 0.01, s.shape),
                "force": 2 * s + rng.normal(0, 0.05, s.shape),
                "d": -s + rng.normal(0, 0.05, s.shape),
            }
        )
    ex = GMRExpert.fit({"a": demos}, {"a": spec}, alpha=2.0)
    out = ex.step(
        Observation(
            0,
            "a",
            "",
            0.5,
            {"pos": np.array([0.5]), "force": np.array([1.0]), "d": np.array([5.0])},
        )
    )
    assert out.anomaly  # only the distance modality is off
    assert out.details["dist/epsilon"] > 1 >= out.details["force/epsilon"]
    assert out.confidence == pytest.approx(out.details["dist/confidence"])
    ok = ex.step(
        Observation(
            0,
            "a",
            "",
            0.5,
            {"pos": np.array([0.5]), "force": np.array([1.0]), "d": np.array([-0.5])},
        )
    )
    assert not ok.anomaly
    assert ok.confidence == pytest.approx(
        max(ok.details["force/confidence"], ok.details["dist/confidence"])
    )


def test_a_modality_off_the_course_is_not_judged_and_an_input_off_it_abstains():
    # A pose held away from the course by design (a resumed skill's wait at its retreat pose):
    # the position that would alarm is left out, the force is judged as usual.
    s = 0.5
    pos = np.array([s, np.sin(3 * s), np.cos(2 * s)])
    off_pos = pos + np.array([0.0, 0.0, 0.3])  # 30 cm off the course
    spec = GMRSpec(inputs=("s",), outputs={"pos": ("pos",), "force": ("force",)}, n_components=4)
    demos = [{"s": d["pos"][:, :1], **d} for d in _demos(np.random.default_rng(4))]
    ex = GMRExpert.fit({"push": demos}, {"push": spec}, alpha=LN3)

    def obs(p, f, off=()):
        return Observation(0.0, "push", "push", 0.5, {"s": p[:1], "pos": p, "force": f}, None, off)

    good_force, pushed = np.array([2.5, -0.5, 1.0]), np.array([2.5 + 3.0, -0.5, 1.0])  # N
    assert ex.step(obs(off_pos, good_force)).anomaly  # on the course, 30 cm off is anomalous
    waiting = ex.step(obs(off_pos, good_force, off=("pos",)))
    assert not waiting.anomaly and waiting.confidence > 0.5
    assert "pos/epsilon" not in waiting.details and waiting.details["pos/D_M"] > 3.0
    assert ex.step(obs(off_pos, pushed, off=("pos",))).anomaly  # a push is still a push
    assert ex.step(obs(off_pos, good_force, off=("pos", "force"))).confidence == 0.0
    assert ex.step(obs(off_pos, good_force, off=("s",))).confidence == 0.0  # input off course
    assert ex.step(obs(pos, good_force, off=("torque",))) == ex.step(obs(pos, good_force))


def test_bad_input():
    ex = _expert()
    pos, f = np.zeros(3), np.zeros(3)
    # A missing group is an error by default (a typo must not switch the expert off);
    # an expert built with missing="abstain" abstains as every expert did before.
    with pytest.raises(ValueError, match=r"feature groups \['force'\] missing"):
        ex.step(Observation(0, "push", "", 0.0, {"pos": pos}))
    lenient = GMRExpert(ex.models, alpha=ex.alpha, missing="abstain")
    assert lenient.step(Observation(0, "push", "", 0.0, {"pos": pos})).confidence == 0.0
    with pytest.raises(ValueError, match=r"'force'.*expected shape \(3,\), got \(2,\)"):
        ex.step(_obs(pos, np.zeros(2)))
    with pytest.raises(ValueError, match="'pos' contains NaN"):
        ex.step(_obs(np.array([0.0, np.nan, 0.0]), f))
    with pytest.raises(ValueError, match=r"unknown skill 'pour'; known skills: \['push'\]"):
        ex.step(_obs(pos, f, skill="pour"))
    with pytest.raises(ValueError, match="unknown skill"):
        ex.reset("pour")
    with pytest.raises(ValueError, match="alpha"):
        GMRExpert(ex.models, alpha=-1.0)
    with pytest.raises(ValueError, match="feature group 'force' missing"):
        fit_gmr([{"pos": np.zeros((10, 3))}], SPEC)


def test_noise_floor_bounds_how_certain_a_component_may_be():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 1.0, (400, 1))
    episodes = [{"x": x, "y": 2.0 * x + rng.normal(0.0, 1e-4, (400, 1))}]
    tight = fit_gmr(episodes, GMRSpec(("x",), {"y": ("y",)}, n_components=2), seed=0)
    floored = fit_gmr(
        episodes, GMRSpec(("x",), {"y": ("y",)}, n_components=2, noise={"y": 0.1}), seed=0
    )
    x_in, y_out = np.array([0.5]), np.array([1.0 + 0.3])  # 0.3 off the line y = 2x
    assert tight.step(x_in, y_out).d_m[0] > 100.0
    # Conditional std ~ the 0.1 floor (plus the input's share): a 0.3 deviation is ~3 sigma.
    assert 2.0 < floored.step(x_in, y_out).d_m[0] < 3.1


def test_noise_floor_of_an_unknown_group_is_an_error():
    episodes = [{"x": np.zeros((20, 1)) + np.arange(20)[:, None], "y": np.ones((20, 1))}]
    with pytest.raises(ValueError, match="noise names groups"):
        fit_gmr(episodes, GMRSpec(("x",), {"y": ("y",)}, 1, noise={"force": 1.0}))


def test_min_threshold_bounds_d_max_from_below():
    rng = np.random.default_rng(1)
    x = rng.uniform(0.0, 1.0, (300, 1))
    episodes = [{"x": x, "y": 2.0 * x + rng.normal(0.0, 0.01, (300, 1))}]
    plain = fit_gmr(episodes, GMRSpec(("x",), {"y": ("y",)}, 2), seed=0)
    bounded = fit_gmr(episodes, GMRSpec(("x",), {"y": ("y",)}, 2, min_threshold=10.0), seed=0)
    assert plain.d_max_.max() < 10.0
    np.testing.assert_allclose(bounded.d_max_, 10.0)


def _offset_executions(n: int, seed: int) -> list[dict]:
    """n executions of a 1 m ramp, each shifted by its own offset (std 1 cm), sensor-clean."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.0, 1.0, 200)[:, None]
    return [{"x": x, "y": x + rng.normal(0.0, 0.01)} for _ in range(n)]


@pytest.mark.parametrize("n", [4, 12])
def test_training_maximum_of_offset_executions_stays_below_sqrt_n_minus_1(n):
    # Samuelson's inequality: under the (1/N) covariance of N executions, none lies farther
    # than sqrt(N - 1); the reason 4 clean demonstrations need a floor and 12 less so.
    spec = GMRSpec(("x",), {"y": ("y",)}, n_components=1, min_threshold=2.5)
    model = fit_gmr(_offset_executions(n, seed=3), spec, seed=0)
    report = model.threshold_report()["modalities"]
    assert report["y"]["training_max"][2] <= math.sqrt(n - 1) + 1e-6
    assert report["y"]["training_max"][2] > 0.5 * math.sqrt(n - 1)
    # The floor raised the threshold exactly where the training maximum fell short of it,
    # which with 4 executions it always does (sqrt(3) = 1.73 < 2.5).
    assert report["y"]["set_by_floor"] == int(report["y"]["training_max"][2] < 2.5)
    if n == 4:
        assert report["y"]["set_by_floor"] == 1
    np.testing.assert_allclose(model.d_max_, np.maximum(model.d_max_data_, 2.5))


def test_threshold_report_needs_a_calibrated_model():
    with pytest.raises(ValueError, match="calibrated in this process"):
        _random_model(np.random.default_rng(0), 2, 1, {"f": 1})[0].threshold_report()


def test_a_pickled_expert_judges_as_the_original():
    # Models travel to worker processes by pickle (training's VLM-data episodes). The step's
    # buffers are views into one array; unpickled as copies they would condition every tick
    # on a zero input (76 % of a nominal pour's ticks called anomalous).
    import pickle

    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 1.0, (400, 1))
    episodes = [{"x": x, "y": np.hstack([np.sin(3 * x), x**2]) + rng.normal(0, 0.01, (400, 2))}]
    expert = GMRExpert.fit({"s": episodes}, {"s": GMRSpec(("x",), {"y": ("y",)}, 3)}, alpha=2.0)
    copy = pickle.loads(pickle.dumps(expert))
    for xi in (0.1, 0.5, 0.9):
        obs = Observation(
            0.0, "s", "", xi, {"x": np.array([xi]), "y": np.array([np.sin(3 * xi), xi**2])}
        )
        a, b = expert.step(obs), copy.step(obs)
        assert (a.anomaly, a.confidence, a.details) == (b.anomaly, b.confidence, b.details)
        assert not a.anomaly  # on the training curve


def test_a_refitted_expert_accepts_its_own_executor_course_and_keeps_settings():
    """A second executor whose force runs 1 N above the demonstrations': the shipped expert
    flags its course, the expert refitted on its executions does not, and still flags +3 N."""
    trained = GMRExpert(_expert().models, alpha=LN3, alpha_normal=4.0, name="mine")
    rng = np.random.default_rng(8)
    own = _demos(rng)
    for e in own:
        e["force"] = e["force"] + np.array([1.0, 0.0, 0.0])  # N
    refitted = trained.refit({"push": own}, min_threshold=1.5)
    s = 0.5
    pos = np.array([s, np.sin(3 * s), np.cos(2 * s)])
    course = np.array([3.5, -0.5, 1.0])  # the second executor's nominal force at s = 0.5
    assert trained.step(_obs(pos, course)).anomaly
    assert not refitted.step(_obs(pos, course)).anomaly
    assert refitted.step(_obs(pos, course + np.array([3.0, 0.0, 0.0]))).anomaly
    assert (refitted.alpha, refitted.alpha_normal, refitted.name) == (LN3, 4.0, "mine")
    assert refitted.models["push"].spec.min_threshold == 1.5
    assert trained.models["push"].spec.min_threshold == 0.0  # the original is untouched
    with pytest.raises(ValueError, match="no model for skills \\['lift'\\]"):
        trained.refit({"lift": own})
    with pytest.raises(ValueError, match="no fields \\['threshold'\\]"):
        trained.refit({"push": own}, threshold=2.0)


def test_a_monitor_judges_with_the_expert_put_in_place_of_one():
    from detectors import Monitor

    monitor = Monitor({"gmr": _expert()})
    strict = GMRExpert(_expert().models, alpha=LN3)
    monitor.replace_expert("gmr", strict)
    assert monitor.experts["gmr"] is strict
    with pytest.raises(ValueError, match="no expert 'vlm' to replace"):
        monitor.replace_expert("vlm", strict)
    with pytest.raises(ValueError, match="lacks name/reset"):
        monitor.replace_expert("gmr", object())
