"""The parts of :class:`skills.executor.TaskExecutor`, one job each.

    :mod:`~skills.execution.reports`   Tick, Outcome, Interruption, the episode's tally
    :mod:`~skills.execution.settings`  ExecutorSettings and the hook types
    :mod:`~skills.execution.setpoint`  the last commanded setpoint, what motions start from
    :mod:`~skills.execution.ticker`    when a monitor tick and a camera frame are due; the tick
    :mod:`~skills.execution.control`   one control step at a time; motions and holds
    :mod:`~skills.execution.reaction`  the supervisor's reaction to an anomaly
    :mod:`~skills.execution.stepper`   a DMP skill advanced under the controller (one try)
    :mod:`~skills.execution.recovery`  the recover policy's retry loop

Import the public names from :mod:`skills.executor`.
"""
