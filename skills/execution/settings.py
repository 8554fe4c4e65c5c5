"""The executor's settings: rates, settle time, time limit and the hooks it calls."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from skills.execution.reports import Tick

# Called before each tick's features are read: (skill id, progress); the world's timed events.
PreTickHook = Callable[[str, float], None]
# Called with every tick after the monitor has judged it (recorders).
PostTickHook = Callable[[Tick], None]


@dataclass
class ExecutorSettings:
    """Timing of the executor: a monitor tick every ``control_steps_per_tick`` control steps
    (``RatesConfig.control_steps_per_monitor``), a camera frame on the first tick at least
    ``camera_period`` s after the last one (None: no camera); the other periods in s."""

    control_steps_per_tick: int = 50  # 20 Hz at a 1 kHz control rate
    camera_period: float | None = 0.1
    skill_period: float = 0.01
    settle_time: float = 1.0
    time_limit: float | None = None  # s: end the episode as "timeout" once the clock reaches it
    hooks_pre: list[PreTickHook] = field(default_factory=list)
    hooks_post: list[PostTickHook] = field(default_factory=list)
    # Called when the policy is about to react; True means "go on open loop instead" (the run
    # was branched there: demo.run.twin forks the open-loop twin at this point).
    on_reaction: Callable[[], bool] | None = None
    # Locate the named object again before a retry (the world updates what object_pose
    # reports: e.g. a mislocated glass is found where it stands). None: poses stay as they are.
    reperceive: Callable[[str], None] | None = None
