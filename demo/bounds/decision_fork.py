"""Decisions forced at many times in one episode, each forked from a paused open-loop run.

The point of no return (:mod:`demo.bounds.ponr`) asks, for several times ``T``, whether a decision
forced at ``T`` prevents the harm. Until ``T`` such a run is the open-loop run, bit for bit (the
``at_time`` oracle abstains and the policy is consulted only on an alarm), so re-simulating
it from the start repeats a prefix that grows with ``T``. Here one process, the *server*, runs
the episode open loop and pauses at a tick; for every query it forks a child that sets the
oracle's time to ``T``, runs on to the episode's end and answers whether the world was harmed.
A bisection only ever queries later than its last prevented time, so after each prevented
answer the server may advance to that time and pause there: every query then simulates only
``T`` minus the server's time, plus the reaction, instead of the whole episode.

The answers equal a full re-simulation's: the server pauses after the monitor's step of the
latest tick before the requested time, so the child's oracle fires at the first tick at or
after ``T``, as it would from the start. A query before the server's time (and ``T = 0``,
before the first tick) is re-simulated from the start instead.

Used only where :func:`demo.run.twin.fork_available` says a fork is safe.
"""

from __future__ import annotations

import math
import os
import traceback
from multiprocessing import Pipe
from typing import Any

from demo.run.oracle import with_oracle
from demo.run.rollout import Harness, RunInputs, build_rollout
from demo.run.twin import die_with_parent

_EPS = 1e-9  # s


def forced_decision(inputs: RunInputs, at_t: float) -> RunInputs:
    """The same scenario with its monitor replaced by a decision forced at ``at_t`` s (the
    ``at_time`` oracle, unfiltered; ``math.inf``: a decision that never comes)."""
    return with_oracle(inputs, "at_time", at_t)


class _PauseHook:
    """The server's post-tick hook: pause at the last tick before ``until`` and serve."""

    def __init__(self, conn: Any, period: float):
        self.conn = conn
        self.period = period
        self.until = 0.0  # s
        self.rollout: Any = None
        self.in_child = False

    def __call__(self, tick: Any) -> None:
        if self.in_child or tick.t + self.period + _EPS < self.until:
            return
        while True:
            command, value = self.conn.recv()
            if command == "advance":
                self.until = value
                if tick.t + self.period + _EPS < self.until:
                    return  # simulate on to the new pause
            elif command == "try":
                if self._fork(value):
                    return  # the child: on with the decision at ``value``
            else:  # "stop"
                os._exit(0)

    def _fork(self, at_t: float) -> bool:
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:
            die_with_parent(parent)
            self.in_child = True
            self.rollout.monitor.experts["oracle"].latency = at_t
            return True
        _, status = os.waitpid(pid, 0)
        if not os.WIFEXITED(status):  # killed: it could not answer itself
            self.conn.send(("error", f"the run deciding at {at_t} s died (status {status})"))
        return False


def _serve(inputs: RunInputs, episode: int, policy: str, conn: Any) -> None:
    """The server process: the episode open loop (a decision that never comes), paused by
    :class:`_PauseHook`; a child answers ``("harmed", bool)``. Never returns."""
    hook = _PauseHook(conn, inputs.scenario.rates.monitor_period)
    code = 1
    try:
        never = forced_decision(inputs, math.inf)
        harness = Harness(record=False, hooks_post=(hook,))
        with build_rollout(
            never.scenario, inputs.task, inputs.models, episode, policy=policy, harness=harness
        ) as rollout:
            hook.rollout = rollout
            rollout.run()
            harmed = bool(rollout.world.harmed())
        conn.send(("harmed", harmed) if hook.in_child else ("ended", None))
        code = 0
    except BaseException:
        conn.send(("error", traceback.format_exc(limit=-8)))
    finally:
        os._exit(code)


class ForkedDecisions:
    """Whether a decision forced at ``T`` prevents the harm of one episode, for many ``T``.

    Call :meth:`prevented` with any times; those at or after the latest prevented time are
    forked from the paused server, earlier ones re-simulated (:func:`full_run_prevented`).
    Use as a context manager: leaving it ends the server.
    """

    def __init__(self, inputs: RunInputs, episode: int, policy: str):
        self.inputs, self.episode, self.policy = inputs, episode, policy
        self.until = 0.0  # s: where the server pauses
        self.forked = self.resimulated = 0
        self._answers: dict[float, bool] = {}
        self._conn, server_conn = Pipe()
        parent = os.getpid()
        self._pid = os.fork()
        if self._pid == 0:
            self._conn.close()
            die_with_parent(parent)
            _serve(inputs, episode, policy, server_conn)
        server_conn.close()

    def prevented(self, at_t: float) -> bool:
        if at_t in self._answers:
            return self._answers[at_t]
        if at_t > _EPS and at_t + _EPS >= self.until:
            try:
                self._conn.send(("try", at_t))
                kind, value = self._conn.recv()
            except (EOFError, BrokenPipeError):
                kind, value = "error", "the paused run ended without an answer"
            if kind != "harmed":
                raise RuntimeError(f"episode {self.episode}, decision at {at_t} s: {value}")
            answer, self.forked = not value, self.forked + 1
            if answer:  # later queries come after it: pause there
                self.until = at_t
                self._conn.send(("advance", at_t))
        else:
            answer = full_run_prevented(self.inputs, self.episode, self.policy, at_t)
            self.resimulated += 1
        self._answers[at_t] = answer
        return answer

    def close(self) -> None:
        if self._pid is None:
            return
        try:
            self._conn.send(("stop", None))
        except (BrokenPipeError, OSError):
            pass
        self._conn.close()
        os.waitpid(self._pid, 0)
        self._pid = None

    def __enter__(self) -> ForkedDecisions:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def full_run_prevented(inputs: RunInputs, episode: int, policy: str, at_t: float) -> bool:
    """Whether a decision forced at ``at_t`` prevents the harm, simulated from the start."""
    forced = forced_decision(inputs, at_t)
    with build_rollout(
        forced.scenario,
        inputs.task,
        inputs.models,
        episode,
        policy=policy,
        harness=Harness(record=False),
    ) as rollout:
        rollout.run()
        return not rollout.world.harmed()
