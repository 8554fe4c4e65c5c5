"""A monitor tick as an environment reports it (``info["ticks"]``), and back.

The environment runs the project's tick machinery (:class:`skills.execution.ticker.MonitorTicker`)
without a monitor: at each tick the world's timed events run, the features are read and, when
due, a camera frame is taken, exactly as in a rollout. What the tick saw goes into ``info`` as
plain values (Gymnasium compares and copies infos; dataclasses holding arrays it cannot), with
the world's state at that instant (ground truth, harm, log values: read at the tick, not at the
end of the step, since the world moves on between them). A wrapper rebuilds the monitor's
:class:`~detectors.contracts.Observation` and the recorder's tick from it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demo.run.recorder import WorldState
from detectors.contracts import Decision, Observation
from skills.execution.reports import Tick


def tick_info(tick: Tick, state: WorldState) -> dict[str, Any]:
    """One tick as plain values: when (``t`` s), what ran (``skill``, ``progress``, ``phase``,
    ``attempt``, ``execution``: the monitored execution it belongs to), what the monitor is to
    see (``description``, ``features``, ``frame`` or None, ``frame_t``, ``off_course``,
    ``tcp_pose_base``: position and quaternion or None) and the world then
    (``ground_truth``, ``harmed``, ``world``: its log values)."""
    obs = tick.observation
    return {
        "index": tick.index,
        "t": tick.t,
        "skill": tick.skill,
        "progress": tick.progress,
        "phase": tick.phase,
        "attempt": tick.attempt,
        "execution": tick.execution,
        "description": obs.description,
        "features": {g: np.array(v, dtype=float) for g, v in obs.features.items()},
        "frame": None if obs.frame is None else obs.frame.copy(),
        "frame_t": obs.frame_t,
        "off_course": tuple(obs.off_course),
        "tcp_pose_base": None
        if obs.tcp_pose_base is None
        else tuple(np.array(v, dtype=float) for v in obs.tcp_pose_base),
        "ground_truth": bool(state.ground_truth),
        "harmed": bool(state.harmed),
        "world": dict(state.values),
    }


def observation_of(info: dict[str, Any]) -> Observation:
    """The monitor's observation of a tick reported by :func:`tick_info`."""
    return Observation(
        t=info["t"],
        skill=info["skill"],
        description=info["description"],
        progress=info["progress"],
        features=info["features"],
        frame=info["frame"],
        off_course=info["off_course"],
        frame_t=info.get("frame_t"),
        tcp_pose_base=info.get("tcp_pose_base"),
    )


def tick_of(info: dict[str, Any], decision: Decision | None) -> Tick:
    """The recorder's tick of a reported tick, with the monitor's ``decision`` on it."""
    return Tick(
        info["index"],
        info["t"],
        info["skill"],
        info["progress"],
        info["phase"],
        observation_of(info),
        decision,
        info["attempt"],
        info["execution"],
    )


def world_state_of(info: dict[str, Any]) -> WorldState:
    """The world's state at a reported tick."""
    return WorldState(info["ground_truth"], info["harmed"], info["world"])
