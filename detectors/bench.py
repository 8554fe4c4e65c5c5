"""Timing benchmarks of the detectors (the CLI's ``moe-demo bench`` reports them).

Each function returns a plain dict of figures. Nothing here is asserted by tests: timings
depend on the machine. Models are random (no training), which does not change their cost.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence

import numpy as np
import torch

from detectors.contracts import Observation
from detectors.gmr import GMRModel, GMRSpec
from detectors.gmr_expert import GMRExpert
from detectors.monitor import Monitor
from detectors.vlm import ExpectedStates, VLMExpert
from detectors.vlm_model import ConditionNet, FrameNormalisation, VLMModel, WordTokenizer


def _time_us(fn: Callable[[], object], n: int, warmup: int = 50) -> float:
    """Median over 5 repeats of the mean time per call (us)."""
    for _ in range(warmup):
        fn()
    runs = []
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        runs.append((time.perf_counter() - t) / n * 1e6)
    return float(np.median(runs))


def random_gmr(
    n_components: int, d_in: int, d_out: int, seed: int = 0, modalities: int = 1
) -> GMRModel:
    """A random, calibrated GMR model with ``modalities`` output modalities."""
    rng = np.random.default_rng(seed)
    d = d_in + d_out
    a = rng.normal(size=(n_components, d, d))
    cov = a @ np.swapaxes(a, 1, 2) + 0.5 * np.eye(d)
    sizes = np.array_split(np.arange(d_out), modalities)
    dims = {"in": d_in, **{f"out{i}": len(s) for i, s in enumerate(sizes)}}
    spec = GMRSpec(
        inputs=("in",),
        outputs={f"m{i}": (f"out{i}",) for i in range(modalities)},
        n_components=n_components,
    )
    model = GMRModel.from_gmm(
        spec, dims, rng.dirichlet(np.ones(n_components)), rng.normal(size=(n_components, d)), cov
    )
    x = rng.normal(size=(200, d))
    return model.calibrate(x[:, :d_in], x[:, d_in:])


def bench_gmr_vs_package(n_components: int = 10, d_in: int = 6, d_out: int = 3) -> dict:
    """Our GMR step vs the ``gmr`` package's ``condition()`` + moment matching + Mahalanobis.

    Returns:
        ``ours_us``, ``gmr_package_us`` (None if the package is missing), ``max_abs_diff`` of
        the Mahalanobis distances over 100 random inputs.
    """
    model = random_gmr(n_components, d_in, d_out)
    rng = np.random.default_rng(1)
    xs = rng.normal(size=(100, d_in + d_out))
    ours = _time_us(lambda: model.step(xs[0, :d_in], xs[0, d_in:]), n=5000)
    try:  # the gmr package is optional (the dev extra): the comparison is skipped without it
        from gmr import GMM
    except ImportError:
        return {"ours_us": ours, "gmr_package_us": None, "max_abs_diff": None}
    gmm = GMM(n_components, model.priors_, model.means_, model.covariances_)
    idx = np.arange(d_in)

    def package(x: np.ndarray) -> float:
        mvn = gmm.condition(idx, x[:d_in]).to_mvn()
        e = x[d_in:] - mvn.mean
        return float(np.sqrt(e @ np.linalg.solve(mvn.covariance, e)))

    diff = max(abs(package(x) - model.step(x[:d_in], x[d_in:]).d_m[0]) for x in xs)
    theirs = _time_us(lambda: package(xs[0]), n=200, warmup=5)
    return {
        "K": n_components,
        "d_in": d_in,
        "d_out": d_out,
        "ours_us": ours,
        "gmr_package_us": theirs,
        "speedup": theirs / ours,
        "max_abs_diff": float(diff),
    }


def bench_gmr_grid(
    ks: Sequence[int] = (2, 5, 10, 20), dims: Sequence[int] = (6, 12, 24), d_out: int = 3
) -> dict:
    """GMR step time (us) for K x total feature dimension (``d_out`` outputs, rest inputs)."""
    out = {}
    for k in ks:
        for d in dims:
            m = random_gmr(k, d - d_out, d_out)
            x = np.random.default_rng(2).normal(size=d)
            xi, xo = x[: d - d_out], x[d - d_out :]
            out[f"K={k},dim={d}"] = _time_us(lambda m=m, xi=xi, xo=xo: m.step(xi, xo), n=2000)
    return out


def random_vlm(img_size: int = 64, seed: int = 0) -> VLMModel:
    """An untrained VLM of the default architecture."""
    tok = WordTokenizer.build(["pour the juice into the glass", "grasp the bottle"])
    arch = {"vocab_size": len(tok.vocab), "max_text_len": tok.max_len, "img_size": img_size}
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = ConditionNet(**arch)
    return VLMModel(net, tok, FrameNormalisation(img_size, (0.5,) * 3, (0.25,) * 3), arch=arch)


class _Threads:
    """Temporarily set torch's intra-op thread count."""

    def __init__(self, n: int) -> None:
        self.n, self.old = n, torch.get_num_threads()

    def __enter__(self) -> None:
        torch.set_num_threads(self.n)

    def __exit__(self, *exc: object) -> None:
        torch.set_num_threads(self.old)


def bench_vlm(frame_hw: tuple[int, int] = (64, 64), threads: int = 1) -> dict:
    """VLM inference per frame at batch 1 (ms), including resizing and normalisation."""
    model = random_vlm()
    frame = np.random.default_rng(0).integers(0, 256, size=(*frame_hw, 3), dtype=np.uint8)
    with _Threads(threads):
        ms = (
            _time_us(
                lambda: model.predict_proba(frame, "pour the juice into the glass"),
                n=100,
                warmup=20,
            )
            / 1e3
        )
    return {
        "img_size": model.img_size,
        "frame_hw": list(frame_hw),
        "threads": threads,
        "ms_per_frame": ms,
    }


def bench_monitor(frame_hw: tuple[int, int] = (64, 64), threads: int = 1) -> dict:
    """``Monitor.step`` (us) without a frame and with one, GMR (K=10, 6 in, 3 out) + VLM."""
    gmr = GMRExpert({"pour": random_gmr(10, 6, 3)}, alpha=1.0)
    g = ExpectedStates.from_table(
        [(0.0, 0.5, {"pre"}), (0.5, 0.7, {"pre", "effect"}), (0.7, 1.0, {"effect"})]
    )
    vlm = VLMExpert(random_vlm(), {"pour": g})
    mon = Monitor({"gmr": gmr, "vlm": vlm})
    mon.reset("pour")
    rng = np.random.default_rng(0)
    feats = {"in": rng.normal(size=6), "out0": rng.normal(size=3)}
    frame = rng.integers(0, 256, size=(*frame_hw, 3), dtype=np.uint8)
    no_frame = Observation(0.0, "pour", "pour the juice", 0.3, feats, None)
    with_frame = Observation(0.0, "pour", "pour the juice", 0.3, feats, frame)
    with _Threads(threads):
        mon.step(with_frame)
        t_none = _time_us(lambda: mon.step(no_frame), n=5000)
        t_frame = _time_us(lambda: mon.step(with_frame), n=100, warmup=20)
    return {"step_no_frame_us": t_none, "step_with_frame_us": t_frame, "threads": threads}


def run_all() -> dict:
    """Every benchmark, as one dict."""
    return {
        "gmr_vs_package": bench_gmr_vs_package(),
        "gmr_grid_us": bench_gmr_grid(),
        "vlm": bench_vlm(),
        "vlm_480x640": bench_vlm(frame_hw=(480, 640)),
        "monitor": bench_monitor(),
    }


if __name__ == "__main__":
    print(json.dumps(run_all(), indent=2))
