"""Acceptance experiments for the simulated arm under Cartesian impedance control.

Each function runs one experiment on a fresh :class:`robots.sim_robot.PandaSim` and returns its
figures in SI units; the tests assert them and ``moe-demo demo`` prints them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from robots.config import ControllerConfig, RatesConfig, RobotConfig, SensorsConfig, WorldConfig
from robots.disturbance import ExternalForce
from robots.impedance import orientation_error
from robots.sim_robot import PandaSim
from robots.world import World


def make_sim(
    controller: ControllerConfig | None = None,
    sensors: SensorsConfig | None = None,
    rates: RatesConfig | None = None,
    world: WorldConfig | None = None,
    robot: RobotConfig | None = None,
) -> PandaSim:
    """A Panda on the table in a fresh DIRECT world, holding its initial pose."""
    sim = PandaSim(World(world, rates), robot, controller, sensors)
    sim.hold_current_pose()
    return sim


def minimum_jerk(p0: np.ndarray, p1: np.ndarray, duration: float, t: float):
    """Position (3,) and velocity (3,) of a minimum-jerk move from p0 to p1 at time t (s)."""
    tau = float(np.clip(t / duration, 0.0, 1.0))
    shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    rate = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
    return p0 + (p1 - p0) * shape, (p1 - p0) * rate


@dataclass(frozen=True)
class HoldResult:
    max_position_error: float  # m
    max_orientation_error: float  # rad


def static_hold(sim: PandaSim, duration: float = 5.0) -> HoldResult:
    """Hold the present pose for ``duration`` s; worst position and orientation error."""
    p0, q0 = sim.tcp_pose()
    sim.command(p0, q0)
    worst_p = worst_r = 0.0
    for _ in range(round(duration / sim.control_period)):
        sim.step()
        p, q = sim.tcp_pose()
        worst_p = max(worst_p, float(np.linalg.norm(p - p0)))
        worst_r = max(worst_r, float(np.linalg.norm(orientation_error(q0, q))))
    return HoldResult(worst_p, worst_r)


@dataclass(frozen=True)
class TrackingResult:
    rms_error: float  # m
    max_error: float  # m
    final_error: float  # m


def track_minimum_jerk(
    sim: PandaSim,
    displacement: tuple[float, float, float] = (0.0, 0.3, 0.0),
    duration: float = 1.5,
    settle: float = 0.3,
) -> TrackingResult:
    """Track a minimum-jerk Cartesian move; errors against the moving setpoint."""
    p0, q0 = sim.tcp_pose()
    p1 = p0 + np.asarray(displacement)
    errors = []
    n = round((duration + settle) / sim.control_period)
    for i in range(n):
        pd, vd = minimum_jerk(p0, p1, duration, (i + 1) * sim.control_period)
        sim.command(pd, q0, np.concatenate((vd, np.zeros(3))))
        sim.step()
        errors.append(float(np.linalg.norm(sim.tcp_pose()[0] - pd)))
    errors_arr = np.asarray(errors)
    return TrackingResult(
        float(np.sqrt(np.mean(errors_arr**2))), float(errors_arr.max()), float(errors_arr[-1])
    )


@dataclass(frozen=True)
class ComplianceResult:
    displacement: float  # m, along the force, at the end of the push
    expected: float  # m, F / K
    residual_after_release: float  # m


def compliance(
    sim: PandaSim, force: float = 20.0, push: float = 2.0, release: float = 2.0
) -> ComplianceResult:
    """Push the TCP with ``force`` N along +x for ``push`` s, then release for ``release`` s.

    The force ramps up and down over 0.2 s around the ``push`` seconds at full force; the
    displacement is read at the end of the full-force phase.
    """
    p0, q0 = sim.tcp_pose()
    sim.command(p0, q0)
    ramp = 0.2
    sim.disturbances = [ExternalForce(sim.time(), push + 2 * ramp, (force, 0.0, 0.0), ramp)]
    for _ in range(round((push + ramp) / sim.control_period)):
        sim.step()
    displaced = float(sim.tcp_pose()[0][0] - p0[0])
    for _ in range(round((release + ramp) / sim.control_period)):
        sim.step()
    sim.disturbances = []
    residual = float(np.linalg.norm(sim.tcp_pose()[0] - p0))
    return ComplianceResult(displaced, force / sim.controller.stiffness[0], residual)


def bench_control(steps: int = 5000, repeats: int = 3) -> dict:
    """Controlled steps per second against bare physics steps of the same world, in one run.

    A controlled step is one physics step with impedance control at the control rate (1 kHz
    by default: one torque computation per physics step). ``repeats`` pairs of ``steps``
    physics steps each, bare then controlled, so that machine load hits both alike: the
    medians, their spreads [min, max], and the median and spread of the per-pair ratio.
    """
    sim = make_sim()
    bare, controlled = [], []
    q_ready = np.asarray(sim.panda.config.initial_q)
    per_control = sim.rates.physics_steps_per_control
    control_steps = max(1, steps // per_control)
    for _ in range(repeats):
        sim.panda.reset(q_ready)  # same posture and contacts for both measurements
        t = time.perf_counter()
        for _ in range(steps):
            sim.world.step()
        bare.append(steps / (time.perf_counter() - t))
        sim.panda.reset(q_ready)
        sim.hold_current_pose()
        t = time.perf_counter()
        for _ in range(control_steps):
            sim.step()
        controlled.append(control_steps * per_control / (time.perf_counter() - t))
    sim.world.close()
    ratios = [c / b for b, c in zip(bare, controlled, strict=True)]
    return {
        "physics_steps_per_s": float(np.median(bare)),
        "physics_steps_per_s_spread": [min(bare), max(bare)],
        "controlled_steps_per_s": float(np.median(controlled)),
        "controlled_steps_per_s_spread": [min(controlled), max(controlled)],
        "ratio": float(np.median(ratios)),
        "ratio_spread": [min(ratios), max(ratios)],
        "steps": steps,
        "repeats": repeats,
    }
