"""Closed loop against its open-loop twin, and the summary of many such pairs.

Each episode runs twice with the same generator: closed loop (the scenario's supervisor, or
``--policy``) and open loop (policy ``none``). Prevention is measured on the pair: the twin shows
what would have happened. A closed run is its twin until its supervisor acts, so the twin is
forked from the closed run at that moment (:mod:`demo.twin`), and a closed run that never
reacted is its own twin (:func:`run_pair`).

Definitions (DESIGN.md):

* ``anomalous``: the open-loop twin's ground truth marks an anomaly at some tick;
* ``harm_bound``: the twin caused harm (a harm figure of its world past its limit: spilled,
  or a force past the damage limit);
* ``prevented``: harm-bound pairs whose closed-loop run caused none; rate over harm-bound;
* ``false_alarms``: pairs whose twin is not anomalous but whose closed-loop supervisor acted
  (under ``recover`` the run may still finish the task); rate over the non-anomalous pairs;
* ``detection_delay_s``: per method, the mean over anomalous twins of (first filtered alarm -
  ground-truth onset), negative when early; ``detection_delay`` their median, quartiles and
  range; ``missed`` counts anomalous twins never flagged;
* every rate also as ``*_ci``: k of n with its 95 % Wilson interval (:mod:`demo.stats`);
  ``nominal_success_ci`` is the closed-loop task success over the non-anomalous pairs;
* ``harm``: per harm figure the world declares, its sum (amounts) or maximum (peaks) over the
  open-loop and the closed-loop runs;
* with oracle runs (``suite --oracle-latency``): ``oracle_prevention_ci``, what the oracle
  alone prevented of the harm-bound pairs, and ``moe_vs_oracle``, the MoE's prevented count
  over the oracle's;
* with points of no return (``suite --ponr``): ``no_return_after_onset_s``, over the
  harm-bound pairs, the time from the ground-truth onset to the point of no return (what an
  oracle may be late by), and ``moe_margin_s``, the point of no return minus the closed run's
  first reaction (median, quartiles, range);
* ``hazard_stop_s``: over closed-loop runs that reacted while the hazard was active (pouring:
  the bottle pouring) and did not retry, the time from the supervisor's decision to the
  hazard's end (the last outflow): mean, max, count;
* task outcomes: ``task_success_ci`` (closed loop) beside ``open_task_success_ci`` (the twins),
  ``outcomes`` (closed runs by :attr:`demo.records.EpisodeRecord.outcome`), ``retries`` (the
  recover policy's: total, most in one run), and ``recovery_time_s``: over closed runs that
  reacted and still succeeded, their episode time minus their twin's (the same episode run
  through without stopping), i.e. what a recovery cost in time (median, quartiles, range).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path

import numpy as np

from demo.episode import METHODS, run_episode
from demo.oracle import with_oracle
from demo.presentation import VideoFrames
from demo.records import OUTCOMES, EpisodePair, EpisodeRecord, PointOfNoReturn
from demo.rollout import RunInputs
from demo.stats import spread, wilson
from demo.twin import TwinFork, fork_available


def run_pair(
    inputs: RunInputs,
    episode: int,
    policy: str | None = None,
    log_dir: Path | None = None,
    keep_frames: bool = False,
    log_frames: bool = False,
    oracle_latency: float | None = None,
    presentation_fps: float | None = None,
    ponr: bool = False,
) -> tuple[EpisodePair, VideoFrames]:
    """Run an episode closed loop and open loop; returns the pair and the closed run's frames
    (``keep_frames``: the monitor's; ``presentation_fps``: the wide view's at that rate,
    :mod:`demo.presentation`).

    With ``oracle_latency`` (s) the episode also runs closed loop with the oracle expert alone
    (unfiltered, firing that long after the ground-truth onset, :func:`demo.oracle.with_oracle`),
    under the same policy: the pair's ``oracle`` record, what a perfect detector prevents.

    With ``ponr``, a harm-bound pair also gets its point of no return and the closed run's
    margin against it (:class:`demo.records.PointOfNoReturn`; forced decisions swept from the
    onset, or bisected, :mod:`demo.ponr`).

    The open-loop twin is forked from the closed run when its policy first reacts (where
    :func:`demo.twin.fork_available`; else simulated after it), and is the closed run itself
    when the policy never reacted.

    Logs go to ``log_dir/SCENARIO_epNNN_POLICY.npz`` (the twin's with policy ``none``;
    ``SCENARIO_test_epNNN_POLICY.npz`` on the test split, so the splits never share a file).
    """
    policy = policy or inputs.scenario.supervisor.type
    split = "" if inputs.scenario.split == "dev" else f"_{inputs.scenario.split}"
    stem = f"{inputs.scenario.name}{split}_ep{episode:03d}"

    def log(policy: str) -> Path | None:
        return None if log_dir is None else log_dir / f"{stem}_{policy}.npz"

    pair, frames = _closed_and_open(
        inputs, episode, policy, log, keep_frames, log_frames, presentation_fps
    )
    if oracle_latency is not None and policy != "none":
        pair.oracle = _oracle_run(inputs, episode, policy, pair.open, oracle_latency, log)
    if ponr and policy != "none" and pair.open.harmed:
        pair.ponr = _point_of_no_return(inputs, episode, policy, pair)
    return pair, frames


def _point_of_no_return(
    inputs: RunInputs, episode: int, policy: str, pair: EpisodePair
) -> PointOfNoReturn:
    """The pair's point of no return, bracketed by its twin's onset and first harm."""
    from demo.ponr import find_point_of_no_return

    twin = pair.open
    harm_t = twin.harm_onset_t if twin.harm_onset_t is not None else twin.sim_seconds
    ponr_t, search, runs = find_point_of_no_return(inputs, episode, policy, twin.gt_onset_t, harm_t)
    decision = pair.closed.reaction_t
    margin = None if ponr_t is None or decision is None else ponr_t - decision
    return PointOfNoReturn(ponr_t, margin, runs, search)


def _oracle_run(
    inputs: RunInputs,
    episode: int,
    policy: str,
    twin: EpisodeRecord,
    latency: float,
    log: Callable[[str], Path | None],
) -> EpisodeRecord:
    """The episode closed loop with the oracle alone. An oracle of the ground-truth onset never
    fires in an episode whose twin never turned anomalous, so there it is that twin (never
    reacting, as the twin) and costs no simulation."""
    if not twin.anomalous:
        return replace(twin, policy=policy, wall_seconds=0.0, log=None)
    record, _, _ = run_episode(
        with_oracle(inputs, "onset", latency), episode, policy, log("oracle")
    )
    return record


def _closed_and_open(
    inputs: RunInputs,
    episode: int,
    policy: str,
    log: Callable[[str], Path | None],
    keep_frames: bool,
    log_frames: bool,
    presentation_fps: float | None = None,
) -> tuple[EpisodePair, VideoFrames]:
    """The closed run and its open-loop twin (forked at the reaction, or the run itself)."""
    if policy == "none":
        closed, _, frames = run_episode(
            inputs,
            episode,
            policy,
            log(policy),
            keep_frames,
            log_frames=log_frames,
            presentation_fps=presentation_fps,
        )
        return EpisodePair(closed, closed), frames
    twin = TwinFork(log("none"), fork=fork_available(inputs.scenario.world.gui))
    try:
        closed, _, frames = run_episode(
            inputs, episode, policy, log(policy), keep_frames, twin, log_frames, presentation_fps
        )
        if twin.in_child:
            twin.send_and_exit(closed)  # the child's run is the twin
        open_ = twin.receive()
    except BaseException:
        if twin.in_child:
            twin.send_and_exit(None)  # the child never returns into the caller's code
        twin.kill()
        raise
    if not twin.reacted:
        return EpisodePair(closed, _as_open_twin(closed, log("none"))), frames
    if open_ is None:  # no fork here, or the child failed: simulate the twin from the start
        open_, _, _ = run_episode(inputs, episode, "none", log("none"), log_frames=log_frames)
    return EpisodePair(closed, open_), frames


def _as_open_twin(closed: EpisodeRecord, log_path: Path | None) -> EpisodeRecord:
    """The open-loop twin of a closed run whose supervisor never acted: that run itself.

    Until its supervisor acts a closed run is its open-loop twin tick for tick (same seed,
    same world, the policy not yet consulted; their logs agree bit for bit up to the reaction),
    so a run that never reacted needs no second simulation. Its log is copied, and the twin
    costs no wall time.
    """
    if log_path is not None and closed.log is not None:
        shutil.copyfile(closed.log, log_path)
    return replace(
        closed,
        policy="none",
        wall_seconds=0.0,
        log=None if log_path is None or closed.log is None else str(log_path),
    )


def _harm(pairs: list[EpisodePair]) -> dict[str, dict]:
    """Per declared harm figure: its unit, limit, and its aggregate over open and closed runs."""
    out = {}
    for figure in pairs[0].open.harm_figures if pairs else ():
        total = sum if figure.aggregate == "sum" else (lambda v: max(v, default=0.0))
        out[figure.name] = {
            "unit": figure.unit,
            "limit": figure.limit,
            "aggregate": figure.aggregate,
            "open": float(total(p.open.harm.get(figure.name, 0.0) for p in pairs)),
            "closed": float(total(p.closed.harm.get(figure.name, 0.0) for p in pairs)),
        }
    return out


def _hazard_stop_s(pairs: list[EpisodePair]) -> dict | None:
    """Decision-to-hazard-end times of the closed runs that have one
    (:attr:`demo.records.EpisodeRecord.hazard_stop_s`): mean, max, count."""
    stops = [p.closed.hazard_stop_s for p in pairs if p.closed.hazard_stop_s is not None]
    if not stops:
        return None
    return {"mean": float(np.mean(stops)), "max": float(np.max(stops)), "n": len(stops)}


def _oracle_figures(harm_bound: list[EpisodePair]) -> dict:
    """With oracle runs: what the oracle prevented (k of the harm-bound pairs that have one)
    and the MoE's prevention as a fraction of it (``moe_vs_oracle``)."""
    judged = [p for p in harm_bound if p.oracle is not None]
    if not judged:
        return {}
    by_oracle = sum(not p.oracle.harmed for p in judged)
    by_moe = sum(not p.closed.harmed for p in judged)
    return {
        "oracle_prevention_ci": _ci(by_oracle, len(judged)),
        "moe_vs_oracle": by_moe / by_oracle if by_oracle else None,
    }


def _ponr_figures(harm_bound: list[EpisodePair]) -> dict:
    """With points of no return: how late an oracle may be, and the MoE's margin
    (:func:`demo.ponr.no_return_figures`)."""
    from demo.ponr import no_return_figures

    judged = [p for p in harm_bound if p.ponr is not None]
    if not judged:
        return {}
    return no_return_figures(
        [
            {
                "gt_onset_t": p.open.gt_onset_t,
                "point_of_no_return_t": p.ponr.point_of_no_return_t,
                "margin_s": p.ponr.margin_s,
            }
            for p in judged
        ]
    )


def _task_outcomes(pairs: list[EpisodePair]) -> dict:
    """Closed runs by outcome, the retries they made and what a recovery cost in time."""
    outcomes = dict.fromkeys(OUTCOMES, 0)
    for p in pairs:
        outcomes[p.closed.outcome] += 1
    retries = [p.closed.retries for p in pairs]
    recovered = [p for p in pairs if p.closed.reaction_t is not None and p.closed.success]
    return {
        "outcomes": outcomes,
        "retries": {"total": sum(retries), "max": max(retries, default=0)},
        "recovery_time_s": spread([p.closed.sim_seconds - p.open.sim_seconds for p in recovered]),
    }


def _ci(k: int, n: int) -> dict | None:
    rate = wilson(k, n)
    return None if rate is None else rate.to_json()


def summarize(
    scenario: str, pairs: Iterable[EpisodePair], wall_seconds: float | None = None
) -> dict:
    """The run summary of a scenario's episode pairs (definitions in the module docstring)."""
    pairs = list(pairs)
    anomalous = [p for p in pairs if p.open.anomalous]
    harm_bound = [p for p in pairs if p.open.harmed]
    prevented = [p for p in harm_bound if not p.closed.harmed]
    nominal = [p for p in pairs if not p.open.anomalous]
    false_alarms = [
        p
        for p in nominal
        if p.closed.reaction_t is not None or (p.policy == "none" and p.closed.false_alarm)
    ]
    delays: dict[str, float | None] = {}
    delay_spread: dict[str, dict | None] = {}
    missed: dict[str, int] = {}
    for method in METHODS:
        values = []
        missed[method] = 0
        for p in anomalous:
            if method not in p.open.first_alarm_t:
                continue
            alarm = p.open.first_alarm_t[method]
            if alarm is None:
                missed[method] += 1
            else:
                values.append(alarm - p.open.gt_onset_t)
        delays[method] = float(np.mean(values)) if values else None
        delay_spread[method] = spread(values)
    runs = [r for p in pairs for r in ((p.closed, p.open) if p.twin_is_separate else (p.closed,))]
    n = len(pairs)
    return {
        "scenario": scenario,
        "policy": pairs[0].policy if pairs else None,
        "episodes": n,
        "anomalous": len(anomalous),
        "harm_bound": len(harm_bound),
        "prevented": len(prevented),
        "prevention_rate": len(prevented) / len(harm_bound) if harm_bound else None,
        "false_alarms": len(false_alarms),
        "false_alarm_rate": len(false_alarms) / len(nominal) if nominal else None,
        "detection_delay_s": delays,
        "detection_delay": delay_spread,
        "missed": missed,
        "task_success_rate": sum(p.closed.success for p in pairs) / n if n else None,
        "prevention_ci": _ci(len(prevented), len(harm_bound)),
        **_oracle_figures(harm_bound),
        **_ponr_figures(harm_bound),
        "false_alarm_ci": _ci(len(false_alarms), len(nominal)),
        "task_success_ci": _ci(sum(p.closed.success for p in pairs), n),
        "nominal_success_ci": _ci(sum(p.closed.success for p in nominal), len(nominal)),
        "open_task_success_ci": _ci(sum(p.open.success for p in pairs), n),
        **_task_outcomes(pairs),
        "harm": _harm(pairs),
        "hazard_stop_s": _hazard_stop_s(pairs),
        "diverged": sum(p.closed.status == "diverged" for p in pairs),
        "sim_seconds": sum(r.sim_seconds for r in runs),
        "wall_seconds": wall_seconds
        if wall_seconds is not None
        else sum(r.wall_seconds for r in runs),
    }


def run_scenario(
    inputs: RunInputs,
    episodes: int,
    policy: str | None,
    log_dir: Path | None,
    on_pair: Callable[[EpisodePair], None] | None = None,
    video_episode: int | None = None,
    log_frames: bool = False,
    presentation_fps: float | None = None,
) -> tuple[dict, list[EpisodePair], VideoFrames]:
    """Run ``episodes`` pairs in this process; returns the summary, the pairs and frames of the
    ``video_episode``'s closed-loop run (with ``presentation_fps``, the wide view's too)."""
    t0 = time.perf_counter()
    pairs, frames = [], VideoFrames()
    for episode in range(episodes):
        pair, kept = run_pair(
            inputs,
            episode,
            policy,
            log_dir,
            keep_frames=episode == video_episode,
            log_frames=log_frames,
            presentation_fps=presentation_fps if episode == video_episode else None,
        )
        if episode == video_episode:
            frames = kept
        pairs.append(pair)
        if on_pair is not None:
            on_pair(pair)
    summary = summarize(inputs.scenario.name, pairs, time.perf_counter() - t0)
    return summary, pairs, frames
