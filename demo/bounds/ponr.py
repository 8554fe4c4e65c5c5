"""``moe-demo ponr SCENARIO...``: the point of no return of each anomalous episode.

The point of no return is the latest decision time up to which every decision still lets the
supervisor's reaction prevent the harm. Episodes are deterministic (one generator per seed,
split and episode), so the same episode can be re-simulated with a decision forced at any time
``T``: the monitor is replaced by the ``at_time`` oracle (:mod:`demo.run.oracle`), unfiltered,
which fires at the first tick at or after ``T``, and the scenario's supervisor reacts.

Prevention is *not* monotone in ``T``: a drop may fall or not depending on where the retreat
catches a push (pouring perturbation, test episode 13: a decision at 13.38 s spills, one at
13.40 s does not; episode 0: 9.52 s prevents, 9.68 s spills, and so do later times before one
at 14.30 s prevents again). A bisection would land on any of these boundaries. So where the
ground truth begins before the harm (a push, a slide, a locked slide), the decision is swept
forward tick by tick from the onset, and the point of no return is the last tick before the
first one that fails:

    T = onset;  while prevented(T + tick) and T + tick <= harm:  T += tick

(None if even a decision at the onset fails: nothing after the onset prevents). Where the
ground truth is the harm itself (overshoot: the first spilled drop), the search is a bisection
on [0, harm], which assumes monotone prevention there; the record says which search it was.

The runs are forked from one paused open-loop run (:mod:`demo.bounds.decision_fork`): the pause
follows the sweep, so each costs one tick plus the reaction, not the whole episode. Per episode
the report gives the ground-truth onset, the harm onset, the point of no return, the MoE's
decision time in its closed run and its margin (point of no return minus decision; positive:
the MoE decided in time with that much to spare; with prevention not monotone, a negative
margin may still have prevented, by luck of timing).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from demo.analysis.stats import wilson
from demo.analysis.summary import no_return_budgets, no_return_figures
from demo.bounds.decision_fork import ForkedDecisions, full_run_prevented
from demo.parallel import parallel_map
from demo.run.episode import run_episode
from demo.run.records import EpisodePair, PointOfNoReturn
from demo.run.rollout import Harness, RunInputs, build_rollout, load_inputs
from demo.run.twin import fork_available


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


class _Harmed(Exception):
    """Raised by :func:`harm_onset`'s hook to end the run at the first harm."""


def harm_onset(inputs: RunInputs, episode: int) -> tuple[float | None, float | None]:
    """The open-loop run's ground-truth onset and the first tick at which it is harmed (s).

    The run ends at that tick: what follows cannot move either time. (Both are read after the
    tick's monitor step, as the recorder and a ``harm`` oracle read them.)
    """
    onset: list[float] = []

    def watch(tick: Any) -> None:
        if not onset and world.ground_truth():
            onset.append(tick.t)
        if world.harmed():
            raise _Harmed(tick.t)

    scenario = inputs.scenario
    harness = Harness(monitor=False, record=False, hooks_post=(watch,))
    with build_rollout(
        scenario, inputs.task, inputs.models, episode, policy="none", harness=harness
    ) as rollout:
        world = rollout.world
        try:
            rollout.run()
        except _Harmed as harm:
            return (onset[0] if onset else None), harm.args[0]
    return (onset[0] if onset else None), None


def first_failure_scan(
    prevented: Callable[[float], bool], start: float, end: float, tick: float
) -> float | None:
    """The last of ``start, start + tick, ...`` (up to ``end``) before the first time that is
    not ``prevented``: every decision up to it prevents. None if ``start`` fails; ``end``'s
    tick if none does."""
    if not prevented(start):
        return None
    k = 1
    while (t := round(start + k * tick, 9)) <= end + 1e-9 and prevented(t):
        k += 1
    return round(start + (k - 1) * tick, 9)


def point_of_no_return(
    prevented: Callable[[float], bool], onset: float | None, harm_t: float, tick: float
) -> tuple[float | None, str]:
    """(the point of no return, ``"scan"`` or ``"bisection"``): swept forward from the
    ground-truth onset where it comes before the harm (:func:`first_failure_scan`), else
    bisected on [0, harm_t] (:func:`bisect_point_of_no_return`). A decision at an onset that
    fails gives a bisection on [0, onset]: the harm was set up before its ground truth."""
    if onset is not None and 0.0 < onset < harm_t:
        if prevented(onset):
            return first_failure_scan(prevented, onset, harm_t, tick), "scan"
        return bisect_point_of_no_return(prevented, 0.0, onset, tick), "bisection"
    return bisect_point_of_no_return(prevented, 0.0, harm_t, tick), "bisection"


@dataclass(frozen=True)
class EpisodePonr:
    episode: int
    gt_onset_t: float | None
    harm_onset_t: float | None
    point_of_no_return_t: float | None
    moe_decision_t: float | None
    margin_s: float | None
    moe_prevented: bool | None
    simulations: int  # runs, each forked one counted as one
    wall_seconds: float
    search: str | None = None  # "scan" (exact) or "bisection" (assumes monotone prevention)


def ponr_policy(policy: str) -> str:
    """The policy whose reaction the point of no return is found for: the scenario's, except
    that ``recover``'s first reaction is its retreat (what follows is a retry, whose harm is
    not the first anomaly's), so it is found with ``retreat``."""
    return "retreat" if policy == "recover" else policy


def find_point_of_no_return(
    inputs: RunInputs,
    episode: int,
    policy: str,
    onset: float | None,
    harm_t: float,
    fork: bool = True,
) -> tuple[float | None, str, int]:
    """(the point of no return in s or None, the search, the runs it took) of an episode whose
    open-loop run has its ground-truth ``onset`` and its first harm at ``harm_t``, for
    ``policy``'s reaction (:func:`ponr_policy`).

    With ``fork`` (and where :func:`demo.run.twin.fork_available`), the forced decisions are forked
    from a paused open-loop run; else each is simulated from the start. Both give the same
    answers.
    """
    policy = ponr_policy(policy)
    tick = inputs.scenario.rates.monitor_period
    if fork and fork_available(gui=False):
        with ForkedDecisions(inputs, episode, policy) as decisions:
            ponr, search = point_of_no_return(decisions.prevented, onset, harm_t, tick)
            return ponr, search, decisions.forked + decisions.resimulated
    answers: dict[float, bool] = {}

    def prevented(at_t: float) -> bool:
        if at_t not in answers:
            answers[at_t] = full_run_prevented(inputs, episode, policy, at_t)
        return answers[at_t]

    ponr, search = point_of_no_return(prevented, onset, harm_t, tick)
    return ponr, search, len(answers)


def episode_ponr(inputs: RunInputs, episode: int, fork: bool = True) -> EpisodePonr:
    """The point of no return of one episode and the MoE's margin against it (its closed
    run under the scenario's policy: its first reaction's time)."""
    wall0 = time.perf_counter()
    gt_onset, harm_t = harm_onset(inputs, episode)
    if harm_t is None:  # never harmed open loop: nothing to prevent
        wall = time.perf_counter() - wall0
        return EpisodePonr(episode, gt_onset, None, None, None, None, None, 1, wall)
    policy = inputs.scenario.supervisor.type
    # The MoE's run first: it sets torch's inference threads, which a fork needs at one.
    moe, _, _ = run_episode(inputs, episode, policy)
    ponr, search, runs = find_point_of_no_return(inputs, episode, policy, gt_onset, harm_t, fork)
    decision = moe.reaction_t
    margin = None if ponr is None or decision is None else ponr - decision
    wall = time.perf_counter() - wall0
    return EpisodePonr(
        episode, gt_onset, harm_t, ponr, decision, margin, not moe.harmed, runs + 2, wall, search
    )


def _job(args: tuple) -> dict:
    path, split, episode = args
    return asdict(episode_ponr(load_inputs(path, split=split), episode))


def scenario_ponr(
    path: str,
    episodes: Sequence[int],
    split: str = "dev",
    workers: int = 1,
    progress: bool = True,
) -> Iterator[dict]:
    """:func:`episode_ponr` for each of ``episodes`` of one scenario, in worker processes,
    yielded as they finish."""
    jobs = [(path, split, e) for e in episodes]
    yield from parallel_map(_job, jobs, workers, "ponr", progress, ordered=False)


READ_OFF = (0.0, 0.05, 0.1, 0.25, 0.5)  # s: oracle latencies the summary reads off


def oracle_latency_prevented(rows: Sequence[dict], latency: float) -> tuple[int, int]:
    """(prevented, harm-bound): how many harm-bound episodes an oracle firing ``latency`` s
    after the ground-truth onset would prevent, read off the points of no return.

    Every decision up to the point of no return prevents, so one at ``onset + latency`` does
    if it comes no later (a lower bound: prevention is not monotone, and a later one may
    prevent too); an episode with no point of no return or no onset counts as not prevented.
    """
    bound = [r for r in rows if r["harm_onset_t"] is not None]
    k = sum(
        1
        for r in bound
        if r["point_of_no_return_t"] is not None
        and r["gt_onset_t"] is not None
        and r["gt_onset_t"] + latency <= r["point_of_no_return_t"] + 1e-9
    )
    return k, len(bound)


def ponr_summary(rows: Sequence[dict]) -> dict:
    """The distribution over a scenario's harm-bound episodes (:func:`no_return_figures`),
    what an oracle late by each of :data:`READ_OFF` saves, the oracle latency that would still
    save half of them, and the MoE's prevention."""
    bound = [r for r in rows if r["harm_onset_t"] is not None]
    budgets = sorted(no_return_budgets(bound))
    half = None  # the largest budget that half the harm-bound episodes have
    if bound and len(budgets) >= (len(bound) + 1) // 2:
        half = budgets[len(budgets) - (len(bound) + 1) // 2]
    moe = [r for r in bound if r["moe_prevented"] is not None]
    rate = wilson(sum(r["moe_prevented"] for r in moe), len(moe))
    figures = no_return_figures(bound)
    return {
        "episodes": len(rows),
        "harm_bound": len(bound),
        "no_return_after_onset_s": figures["no_return_after_onset_s"],
        "unpreventable": figures["unpreventable"],
        "latency_to_prevent_half_s": half,
        "moe_margin_s": figures["moe_margin_s"],
        "moe_prevented": None if rate is None else rate.to_json(),
        "oracle_0s_prevented": oracle_latency_prevented(rows, 0.0),
        "oracle_prevented_by_latency": {
            str(latency): oracle_latency_prevented(rows, latency)[0] for latency in READ_OFF
        },
    }


def pair_point_of_no_return(
    inputs: RunInputs, episode: int, policy: str, pair: EpisodePair
) -> PointOfNoReturn:
    """A harm-bound pair's point of no return, bracketed by its twin's onset and first harm,
    and the closed run's margin against it (``suite --ponr``)."""
    twin = pair.open
    harm_t = twin.harm_onset_t if twin.harm_onset_t is not None else twin.sim_seconds
    ponr_t, search, runs = find_point_of_no_return(inputs, episode, policy, twin.gt_onset_t, harm_t)
    decision = pair.closed.reaction_t
    margin = None if ponr_t is None or decision is None else ponr_t - decision
    return PointOfNoReturn(ponr_t, margin, runs, search)
