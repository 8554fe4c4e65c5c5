"""The open-loop twin as a fork of its closed run, from the moment the supervisor first acts.

A closed run and its open-loop twin are the same run, tick for tick and bit for bit, until the
supervisor acts (same seed, same world; the policy is consulted only on a confirmed anomaly).
Simulating the twin from the start repeats that shared prefix. Instead, when the closed run's
policy is about to react, the process forks (``os.fork``: the child is a copy of the whole
simulation, PyBullet's in-process physics, the monitor, the generators): the parent goes on
closed loop, the child goes on open loop, writes the twin's log and sends its record back
through a pipe. A pair then costs its closed run plus the twin's remainder.

Forking is used only where it is safe: a POSIX ``fork``, no GUI, torch on one intra-op thread
(an OpenMP pool does not survive a fork), and not inside a Ray worker. Elsewhere, or if the
child fails, the twin is simulated from the start as before (:func:`demo.run.runner.run_pair`).
``MOE_DEMO_FORK_TWINS=0`` turns forking off.
"""

from __future__ import annotations

import ctypes
import os
import pickle
import signal
import sys
import time
from pathlib import Path

from demo.run.records import EpisodeRecord


def fork_available(gui: bool) -> bool:
    """Whether this process may fork a twin (see the module docstring)."""
    if not hasattr(os, "fork") or gui or os.environ.get("MOE_DEMO_FORK_TWINS", "1") == "0":
        return False
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        return False
    ray = sys.modules.get("ray")
    return not (ray is not None and ray.is_initialized())


def die_with_parent(parent: int) -> None:
    """In the child: be killed when the parent dies (a killed suite worker leaves no orphan
    simulating on). Linux's ``PR_SET_PDEATHSIG``; elsewhere the child ends with its episode."""
    if sys.platform.startswith("linux"):
        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


class TwinFork:
    """The executor's ``on_reaction`` hook that forks the run into its open-loop twin.

    Called when the policy is about to react, it notes that the run reacted and, with ``fork``,
    forks once: in the child it returns True (the executor then goes on open loop), in the
    parent False (the reaction proceeds).

    Args:
        log_path: Where the child writes the twin's log (None: no log).
        fork: Fork at the reaction (:func:`fork_available`); else only note it.
    """

    def __init__(self, log_path: Path | None, fork: bool = True):
        self.log_path = log_path
        self.fork = fork
        self.reacted = False
        self.in_child = False
        self.child_pid: int | None = None
        self._pipe: int | None = None
        self._fork_time = 0.0

    def __call__(self) -> bool:
        first, self.reacted = not self.reacted, True
        if not (first and self.fork):
            return False  # one branch per run
        read, write = os.pipe()
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:
            os.close(read)
            die_with_parent(parent)
            self.in_child, self._pipe, self._fork_time = True, write, time.perf_counter()
            return True
        os.close(write)
        self.child_pid, self._pipe = pid, read
        return False

    @property
    def wall_seconds(self) -> float:
        """In the child: wall time since the fork (the twin's own cost)."""
        return time.perf_counter() - self._fork_time

    def send_and_exit(self, record: EpisodeRecord | None) -> None:
        """In the child: send the twin's record (None: it failed) and end the process."""
        try:
            data = pickle.dumps(record)
            view = memoryview(data)
            while view:
                view = view[os.write(self._pipe, view) :]
        finally:
            os._exit(0 if record is not None else 1)

    def receive(self) -> EpisodeRecord | None:
        """In the parent: the twin's record once the child ends; None if there was no fork or
        the child failed."""
        if self.child_pid is None:
            return None
        chunks = []
        while chunk := os.read(self._pipe, 1 << 16):
            chunks.append(chunk)
        os.close(self._pipe)
        _, status = os.waitpid(self.child_pid, 0)
        self.child_pid = None
        if status != 0 or not chunks:
            return None
        return pickle.loads(b"".join(chunks))

    def kill(self) -> None:
        """In the parent: end the child (the parent is being interrupted)."""
        if self.child_pid is not None:
            try:
                os.kill(self.child_pid, 9)
                os.waitpid(self.child_pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
            os.close(self._pipe)
            self.child_pid = None
