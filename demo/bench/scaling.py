"""``moe-demo bench scaling``: how a suite's wall time grows with episodes, scenarios and
workers, on the local pool and on Ray.

Each grid point (a number of scenarios, a number of episodes per scenario) runs once per
backend and worker count, the backends one after the other at each point (interleaved, so a
noisy neighbour slows them alike). Every run is a fresh ``suite`` as the command line makes it:
its workers start (one worker runs in this process, as ``moe-demo suite --workers 1`` does; a
Ray run starts and stops its local instance), then runs the open-loop pairs and writes the
results file. Per backend a line ``wall = fixed + per_episode * episodes`` is fitted to its
runs: what a suite costs before its first episode, and what each episode adds.

The figures go to a results file, and the table in docs/performance.md is made from that file
(:func:`scaling_block`), never typed in::

    moe-demo bench scaling --json > docs/results/scaling/bench_scaling.json
    moe-demo bench scaling --from docs/results/scaling/bench_scaling.json --page docs/performance.md

(a folder of its own: the files directly in docs/results/ are what ``moe-demo report`` reads).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from demo.batch.suite import plan_jobs, run_jobs
from demo.errors import UserError
from demo.parallel import stop_fork_server

# (backend, workers): the local pool on one and two workers, Ray on two and on four local
# worker processes (more processes than this machine's cores shows what oversubscribing costs).
CONFIGS = (("local", 1), ("local", 2), ("ray", 2), ("ray", 4))
SCENARIOS = ("pouring/nominal.yaml", "box_grasping/nominal.yaml")
EPISODES = (2, 4)  # per scenario
BEGIN, END = "<!-- scaling:begin -->", "<!-- scaling:end -->"
COMMAND = "moe-demo bench scaling --json > docs/results/scaling/bench_scaling.json"


def _run_suite(paths: Sequence[str], episodes: int, backend: str, workers: int) -> dict:
    """One fresh suite of ``episodes`` open-loop pairs per scenario: wall s and finished jobs."""
    jobs = plan_jobs(list(paths), episodes, "none")
    stop_fork_server()  # the local pool starts its workers as a new command would
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        records = list(run_jobs(jobs, Path(tmp) / "r.jsonl", workers, False, backend))
        wall = time.perf_counter() - t
    if backend == "ray":  # the next Ray run starts its own instance, as a new command would
        sys.modules["ray"].shutdown()
    crashed = sum(r.crashed for r in records)
    if crashed:
        raise UserError(f"bench scaling: {crashed} of {len(records)} jobs crashed")
    return {"jobs": len(records), "wall_s": wall}


def measure_scaling(
    scenarios: Sequence[str] = SCENARIOS,
    episodes: Sequence[int] = EPISODES,
    configs: Sequence[tuple[str, int]] = CONFIGS,
) -> dict:
    """Every (scenarios, episodes) grid point on every backend and worker count, interleaved:
    the runs, and per backend the fitted fixed cost (s) and cost per episode (s)."""
    load_before = os.getloadavg()[0]
    runs = []
    for n_scenarios in sorted({1, len(scenarios)}):
        for n in episodes:
            for backend, workers in configs:
                run = _run_suite(scenarios[:n_scenarios], n, backend, workers)
                runs.append(
                    {
                        "backend": backend,
                        "workers": workers,
                        "scenarios": n_scenarios,
                        "episodes_per_scenario": n,
                        **run,
                        "episodes_per_min": run["jobs"] / run["wall_s"] * 60,
                    }
                )
    return {
        "scenarios": list(scenarios),
        "runs": runs,
        "fits": [_fit(runs, backend, workers) for backend, workers in configs],
        "suite_runs": len(runs),
        # The machine's 1-minute load average before and after: what else ran beside the suites
        "load_average": [load_before, os.getloadavg()[0]],
    }


def _fit(runs: list[dict], backend: str, workers: int) -> dict:
    """Least-squares ``wall = fixed + per_episode * jobs`` over one backend's runs."""
    mine = [r for r in runs if r["backend"] == backend and r["workers"] == workers]
    jobs = np.array([r["jobs"] for r in mine], dtype=float)
    wall = np.array([r["wall_s"] for r in mine])
    if len(set(jobs.tolist())) < 2:  # a line needs two suite lengths
        return {"backend": backend, "workers": workers, "fixed_s": None, "per_episode_s": None}
    per_episode, fixed = np.polyfit(jobs, wall, 1)
    return {
        "backend": backend,
        "workers": workers,
        "fixed_s": float(fixed),
        "per_episode_s": float(per_episode),
    }


def scaling_block(figures: dict, source: str) -> str:
    """The Markdown that goes between the scaling markers of docs/performance.md."""
    runs, fits = figures["runs"], figures["fits"]
    base = {
        (r["scenarios"], r["episodes_per_scenario"]): r["wall_s"]
        for r in runs
        if r["backend"] == "local" and r["workers"] == 1
    }
    before, after = figures["load_average"]
    scenarios = ", ".join(f"`{s}`" for s in figures["scenarios"])
    lines = [
        f"Generated from `{source}` (made by `{COMMAND}`, on a {figures['cpu_count']}-core "
        f"machine whose 1-minute load average was {before:.1f} before and {after:.1f} after) "
        "by `moe-demo bench scaling --from` that file `--page docs/performance.md`; do not "
        f"edit by hand. Scenarios: {scenarios} (the first, or both); open-loop pairs, one run "
        "per cell.",
        "",
        "| backend | workers | scenarios | episodes | wall s | episodes / min "
        "| speed-up over local, 1 worker |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        key = (r["scenarios"], r["episodes_per_scenario"])
        speedup = base[key] / r["wall_s"] if key in base else float("nan")
        lines.append(
            f"| {r['backend']} | {r['workers']} | {r['scenarios']} | {r['jobs']} "
            f"| {r['wall_s']:.1f} | {r['episodes_per_min']:.1f} | {speedup:.2f} |"
        )
    lines += [
        "",
        "Fitted per backend over its runs, wall = fixed + per episode x episodes:",
        "",
        "| backend | workers | fixed s | s per episode |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {f['backend']} | {f['workers']} | {f['fixed_s']:.1f} | {f['per_episode_s']:.2f} |"
        for f in fits
        if f["fixed_s"] is not None
    ]
    return "\n".join(lines)


def write_page(figures: dict, source: str, page: Path) -> None:
    """Put :func:`scaling_block` between the scaling markers of ``page``."""
    text = page.read_text()
    if BEGIN not in text or END not in text:
        raise UserError(f"{page}: no {BEGIN} ... {END} block to put the table in")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    page.write_text(f"{head}{BEGIN}\n{scaling_block(figures, source)}\n{END}{tail}")
