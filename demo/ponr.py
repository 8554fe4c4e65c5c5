"""``moe-demo ponr SCENARIO``: the point of no return of each anomalous episode.

The point of no return is the latest decision time at which the supervisor's reaction still
prevents the harm. Episodes are deterministic (one generator per seed, split and episode), so
the same episode can be re-simulated with a decision forced at any time ``T``: the monitor is
replaced by the ``at_time`` oracle (:mod:`demo.oracle`), unfiltered, which fires at ``T``,
and the scenario's supervisor reacts. Prevention is monotone in ``T`` (deciding later never
spills less), so bisection finds the point of no return to within one monitor tick:

    lo = 0 (prevented), hi = the harm's onset in the open-loop twin (not prevented)
    while hi - lo > tick:  mid = (lo + hi) / 2;  lo, hi = (mid, hi) if prevented(mid) else (lo, mid)

which takes log2(harm onset / tick) re-simulations, about 9 for a harm 10 s into a 50 Hz
episode. Per episode the report gives the ground-truth onset, the harm onset, the point of no
return, the MoE's decision time in the closed run and its margin (point of no return minus
decision; positive: the MoE decided in time with that much to spare).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

from demo.episode import run_episode
from demo.oracle import with_oracle
from demo.rollout import RunInputs, load_inputs
from demo.runner import run_pair


def bisect_point_of_no_return(
    prevented: Callable[[float], bool], lo: float, hi: float, tol: float
) -> float | None:
    """The latest ``T`` in [lo, hi] with ``prevented(T)``, to within ``tol`` (s).

    Assumes ``prevented`` is True up to some time and False after it. Returns None if even
    ``lo`` is not prevented, and ``hi`` if ``hi`` still is.
    """
    if not tol > 0.0:
        raise ValueError(f"tol must be > 0 s, got {tol}")
    if not prevented(lo):
        return None
    if prevented(hi):
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if prevented(mid) else (lo, mid)
    return lo


def forced_decision(inputs: RunInputs, at_t: float) -> RunInputs:
    """The same scenario with its monitor replaced by a decision forced at ``at_t`` s."""
    return with_oracle(inputs, "at_time", at_t)


def harm_onset(inputs: RunInputs, episode: int) -> tuple[float | None, float | None]:
    """The open-loop twin's ground-truth onset and the time its harm first appears (s)."""
    record, _, _ = run_episode(with_oracle(inputs, "harm", 0.0), episode, "none")
    return record.gt_onset_t, record.first_alarm_t.get("moe")


@dataclass(frozen=True)
class EpisodePonr:
    episode: int
    gt_onset_t: float | None
    harm_onset_t: float | None
    point_of_no_return_t: float | None
    moe_decision_t: float | None
    margin_s: float | None
    moe_prevented: bool | None
    simulations: int


def episode_ponr(inputs: RunInputs, episode: int) -> EpisodePonr:
    """The point of no return of one episode and the MoE's margin against it."""
    gt_onset, harm_t = harm_onset(inputs, episode)
    runs = 1
    if harm_t is None:  # never harmed open loop: nothing to prevent
        return EpisodePonr(episode, gt_onset, None, None, None, None, None, runs)
    tick = inputs.scenario.rates.monitor_period
    policy = inputs.scenario.supervisor.type

    def prevented(at_t: float) -> bool:
        nonlocal runs
        runs += 1
        record, _, _ = run_episode(forced_decision(inputs, at_t), episode, policy)
        return not record.harmed

    ponr = bisect_point_of_no_return(prevented, 0.0, harm_t, tick)
    pair, _ = run_pair(inputs, episode)
    runs += 1
    decision = pair.closed.reaction_t
    margin = None if ponr is None or decision is None else ponr - decision
    return EpisodePonr(
        episode, gt_onset, harm_t, ponr, decision, margin, not pair.closed.harmed, runs
    )


def _job(args: tuple) -> dict:
    path, split, episode = args
    return asdict(episode_ponr(load_inputs(path, split=split), episode))


def scenario_ponr(
    path: str, episodes: int, split: str = "dev", workers: int = 1, progress: bool = True
) -> list[dict]:
    """:func:`episode_ponr` for episodes 0..episodes-1 of one scenario, in worker processes."""
    from demo.parallel import parallel_map

    jobs = [(path, split, e) for e in range(episodes)]
    return list(parallel_map(_job, jobs, workers, "ponr", progress))
