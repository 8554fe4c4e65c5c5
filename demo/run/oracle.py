"""The oracle expert: a perfect detector that reads the simulator's truth, for bounds.

How much harm could any detector prevent? An oracle answers it. It sits in the monitor like
any expert (``monitor.experts: [oracle]``, alone or beside ``gmr`` and ``vlm``), goes through
the same majority filter (``monitor.window``; 1 runs it unfiltered) and the same supervisor.
It lives in ``demo/``, not ``detectors/``: it needs the world.

Kinds (``monitor.oracle.kind``):

* ``onset``: fires ``latency`` s after the ground truth first marks the episode anomalous
  (``TaskWorld.ground_truth``; the anomaly's injector defines it, e.g. the bottle tilting
  outside the glass, a push starting);
* ``harm``: fires ``latency`` s after the harm itself first appears (``TaskWorld.harmed``: the
  first spilled particle, a sustained force past the damage limit): what a detector of the
  harm, rather than of its cause, could do at best;
* ``at_time``: fires at ``latency`` s after the episode began, whatever happens: a forced
  decision, with which ``moe-demo ponr`` finds the point of no return.

Once fired it stays fired (its onset is latched for the episode, across skills). Until then it
abstains (confidence 0), so beside other experts it adds its alarms to theirs and takes none
of their decisions away; firing, it answers anomaly with confidence 1.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

from demo.config.scenario import OracleSettings
from detectors import ExpertOutput, Observation

_EPS = 1e-9  # s: a tick at exactly onset + latency fires


class OracleExpert:
    """A perfect detector of ``truth`` (a callable read every tick), ``latency`` s late.

    Args:
        truth: Returns True once the event has happened (ground truth, harm), or None for
            ``at_time`` (fires at ``latency`` s of episode time).
        latency: s between the event (or the episode start) and the oracle's alarm, >= 0.
    """

    def __init__(self, truth: Callable[[], bool] | None, latency: float, name: str = "oracle"):
        if not latency >= 0.0:
            raise ValueError(f"oracle latency must be >= 0 s, got {latency}")
        self.truth = truth
        self.latency = float(latency)
        self.name = name
        self.event_t: float | None = None if truth is not None else 0.0

    def reset(self, skill: str) -> None:
        """A new skill: the latched event stays (it belongs to the episode, not the skill)."""

    def step(self, obs: Observation) -> ExpertOutput:
        if self.event_t is None and self.truth():
            self.event_t = obs.t
        if self.event_t is not None and obs.t + _EPS >= self.event_t + self.latency:
            return ExpertOutput(True, 1.0, {"event_t": self.event_t})
        return ExpertOutput.abstain()


def make_oracle(settings: Any, world: Any) -> OracleExpert:
    """The oracle of a scenario's ``monitor.oracle`` settings, reading ``world``."""
    if settings.kind != "at_time" and world is None:
        raise ValueError("the oracle expert needs the world it reads (build it in a rollout)")
    truth = {"onset": getattr(world, "ground_truth", None), "harm": getattr(world, "harmed", None)}
    return OracleExpert(truth.get(settings.kind), settings.latency)


def with_oracle(inputs: Any, kind: str = "onset", latency: float = 0.0, window: int = 1) -> Any:
    """The same run inputs with the monitor replaced by the oracle alone (default: zero
    latency after the ground-truth onset, unfiltered: the best any detector could do)."""

    monitor = replace(
        inputs.scenario.monitor,
        experts=("oracle",),
        tie_order=("oracle",),
        window=window,
        oracle=OracleSettings(kind=kind, latency=latency),
    )
    return replace(inputs, scenario=replace(inputs.scenario, monitor=monitor))
