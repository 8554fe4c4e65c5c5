"""Closed loop against its open-loop twin.

Each episode runs twice with the same generator: closed loop (the scenario's supervisor, or
``--policy``) and open loop (policy ``none``). Prevention is measured on the pair: the twin shows
what would have happened. A closed run is its twin until its supervisor acts, so the twin is
forked from the closed run at that moment (:mod:`demo.run.twin`), and a closed run that never
reacted is its own twin (:func:`run_pair`). What pairs add up to is
:func:`demo.analysis.summary.summarize`.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

from demo.run.episode import run_episode
from demo.run.options import RunOptions
from demo.run.oracle import with_oracle
from demo.run.presentation import VideoFrames
from demo.run.records import EpisodePair, EpisodeRecord
from demo.run.rollout import RunInputs
from demo.run.twin import TwinFork, fork_available


def log_stem(inputs: RunInputs, episode: int) -> str:
    """``SCENARIO_epNNN`` (``SCENARIO_test_epNNN`` on the test split, so the splits never
    share a file): the start of each of an episode's log names."""
    split = "" if inputs.scenario.split == "dev" else f"_{inputs.scenario.split}"
    return f"{inputs.scenario.name}{split}_ep{episode:03d}"


def run_pair(
    inputs: RunInputs,
    episode: int,
    policy: str | None = None,
    options: RunOptions = RunOptions(),
) -> tuple[EpisodePair, VideoFrames]:
    """Run an episode closed loop and open loop; returns the pair and the closed run's frames
    (``options.keep_frames``: the monitor's; ``options.presentation_fps``: the wide view's at
    that rate, :mod:`demo.run.presentation`).

    With ``options.oracle_latency`` (s) the episode also runs closed loop with the oracle
    expert alone (unfiltered, firing that long after the ground-truth onset,
    :func:`demo.run.oracle.with_oracle`), under the same policy: the pair's ``oracle`` record,
    what a perfect detector prevents.

    The open-loop twin is forked from the closed run when its policy first reacts (where
    :func:`demo.run.twin.fork_available`; else simulated after it), and is the closed run itself
    when the policy never reacted.

    Logs go to ``options.log_dir/STEM_POLICY.npz`` (:func:`log_stem`; the twin's with policy
    ``none``).
    """
    policy = policy or inputs.scenario.supervisor.type
    stem = log_stem(inputs, episode)

    def log(policy: str) -> Path | None:
        return None if options.log_dir is None else Path(options.log_dir) / f"{stem}_{policy}.npz"

    pair, frames = _closed_and_open(inputs, episode, policy, log, options)
    if options.oracle_latency is not None and policy != "none":
        pair.oracle = _oracle_run(inputs, episode, policy, pair.open, options.oracle_latency, log)
    return pair, frames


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
    options: RunOptions,
) -> tuple[EpisodePair, VideoFrames]:
    """The closed run and its open-loop twin (forked at the reaction, or the run itself)."""
    if policy == "none":
        closed, _, frames = run_episode(inputs, episode, policy, log(policy), options=options)
        return EpisodePair(closed, closed), frames
    twin = TwinFork(log("none"), fork=fork_available(inputs.scenario.world.gui))
    try:
        closed, _, frames = run_episode(
            inputs, episode, policy, log(policy), options=options, twin=twin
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
        twin_options = RunOptions(log_frames=options.log_frames)  # the twin is never filmed
        open_, _, _ = run_episode(inputs, episode, "none", log("none"), options=twin_options)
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


def run_scenario(
    inputs: RunInputs,
    episodes: int,
    policy: str | None,
    options: RunOptions = RunOptions(),
    video_episode: int | None = None,
) -> Iterator[tuple[EpisodePair, VideoFrames]]:
    """Run ``episodes`` pairs in this process, yielding each as it finishes with the frames of
    the ``video_episode``'s closed-loop run (kept monitor frames, and the wide view's where
    ``options.presentation_fps`` is set; other episodes' frames are empty)."""
    for episode in range(episodes):
        filmed = episode == video_episode
        episode_options = replace(
            options,
            keep_frames=filmed,
            presentation_fps=options.presentation_fps if filmed else None,
        )
        yield run_pair(inputs, episode, policy, episode_options)
