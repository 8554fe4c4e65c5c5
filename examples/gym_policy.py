"""A policy of your own in a Gymnasium loop, watched by the monitor: a pour that overshoots.

The policy is a few lines around the project's DMP policy (``demo.envs.DMPPolicy``) with a
deliberate error: it believes the glass stands ``--offset`` m (default 8 cm) further along the
pouring direction (+y) than it does, so it tilts the bottle past the rim, as a mislocated glass
would make any policy do. Under ``MonitorWrapper`` (the scenario's reaction, ``retreat``) the
monitor stops it before a drop leaves the glass; with ``--policy none`` (watch only) the same
episode spills; with ``--offset 0`` the pour is the correct one and nothing stops it.

    python examples/gym_policy.py                 # caught, 0 ml spilled
    python examples/gym_policy.py --policy none   # watched only: it spills
    python examples/gym_policy.py --offset 0      # the correct pour, not stopped

With ``--episodes N`` it measures: N episodes of the seed stream (``--split test``, from
``--first-episode``), each run under the reaction and watched only; it prints how many of the
spills the monitor prevented, and with ``--offset 0`` how many correct pours it stopped, each
with its 95 % Wilson interval.

With ``--teach K --models DIR`` it first teaches the monitor this policy's correct pours, as a
user would before trusting it with their own policy: K episodes of the dev stream watched
only, recorded with ``RecordEpisodes``, and ``moe-demo adapt pouring --logs`` on them
(:func:`demo.training.adapt_logs.adapt_from_logs`); the episodes then run under the adapted
monitor in ``DIR``. ``--models DIR`` alone uses a directory taught before.

    python examples/gym_policy.py --teach 5 --models out/gym_taught --episodes 50 --split test

The scene is ``scenarios/pouring/nominal.yaml`` (no anomaly of its own): the error is the
policy's alone.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

import demo.envs  # noqa: F401  (registers MoEDemo/Pouring-v0)
from demo.analysis.report import rate_text
from demo.analysis.stats import wilson
from demo.envs.dmp_policy import DMPPolicy
from demo.envs.monitor_wrapper import MonitorWrapper
from demo.envs.record import RecordEpisodes
from demo.training.adapt_logs import adapt_from_logs


def overshooting(policy, offset: float):
    """``policy`` told that the pour target stands ``offset`` m further along +y (m, world)."""
    shift = np.array([0.0, offset, 0.0, 0.0, 0.0, 0.0, 0.0])  # position, then quaternion

    def act(obs, info):
        objects = dict(obs["objects"], pour_target=obs["objects"]["pour_target"] + shift)
        return policy(dict(obs, objects=objects), info)

    return act


def run(
    offset: float = 0.08,
    policy: str = "retreat",
    seed: int | None = None,
    split: str | None = None,
    episode: int = 0,
    models: str | None = None,
    log_dir: str | None = None,
) -> dict:
    """One episode of the pouring nominal scene under the monitor (``models``: a model
    directory, default the shipped one); what happened. With ``log_dir`` its log is kept."""
    env = MonitorWrapper(gym.make("MoEDemo/Pouring-v0", split=split), policy=policy, models=models)
    if log_dir is not None:
        env = RecordEpisodes(env, log_dir=log_dir)
    act = overshooting(DMPPolicy.for_env(env), offset)
    obs, info = env.reset(seed=seed, options={"episode": episode})
    first_alarm = None  # (t s, skill, expert) of the first confirmed anomaly
    while True:
        obs, _, terminated, truncated, info = env.step(act(obs, info))
        for tick in info["ticks"]:
            if first_alarm is None and tick["decision"]["anomaly"]:
                first_alarm = (tick["t"], tick["skill"], tick["decision"]["expert"])
        if terminated or truncated:
            break
    env.close()
    return {
        "status": info["status"],
        "reason": info["reason"],
        "first_alarm": first_alarm,
        "spilled_ml": info["harm"]["spilled_ml"],
        "harmed": info["harmed"],
        "success": info["success"],
    }


def teach(runs: int, out: str, seed: int | None = None) -> None:
    """The monitor taught ``runs`` correct pours of this policy (dev episodes 0 on, watched
    only), written to the model directory ``out``."""
    with tempfile.TemporaryDirectory() as logs:
        for episode in range(runs):
            run(0.0, "none", seed, "dev", episode, log_dir=logs)
        adapt_from_logs("pouring", [logs], Path(out))


def measure(args: argparse.Namespace) -> None:
    """Prevention (and stops) over ``args.episodes`` episodes, each beside its watched twin."""
    bound = prevented = stopped = 0
    for episode in range(args.first_episode, args.first_episode + args.episodes):
        closed = run(args.offset, args.policy, args.seed, args.split, episode, args.models)
        watched = run(args.offset, "none", args.seed, args.split, episode, args.models)
        stopped += closed["status"] == "halted"
        if watched["harmed"]:
            bound += 1
            prevented += not closed["harmed"]
    where = f"{args.split or 'dev'} split, episodes {args.first_episode} on, offset {args.offset} m"
    where += f", models {args.models or 'shipped'}"
    print(f"spills prevented: {rate_text(wilson(prevented, bound))} ({where})")
    print(f"runs stopped: {rate_text(wilson(stopped, args.episodes))}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--offset", type=float, default=0.08, help="m the glass is misplaced")
    parser.add_argument("--policy", default="retreat", help="none, halt or retreat")
    parser.add_argument("--seed", type=int, help="the scenario's seed, else its own")
    parser.add_argument("--episodes", type=int, help="measure over this many episodes")
    parser.add_argument("--first-episode", type=int, default=0, help="the first of them")
    parser.add_argument("--split", choices=("dev", "test"), help="seed stream (default dev)")
    parser.add_argument("--models", help="model directory (default the shipped one)")
    parser.add_argument("--teach", type=int, help="first teach --models this many correct pours")
    args = parser.parse_args()
    if args.teach:
        if not args.models:
            parser.error("--teach needs --models DIR, the directory to write")
        teach(args.teach, args.models, args.seed)
    if args.episodes:
        measure(args)
        return
    result = run(args.offset, args.policy, args.seed, args.split, models=args.models)
    alarm = result["first_alarm"]
    said = "no alarm" if alarm is None else f"alarm at {alarm[0]:.2f} s in {alarm[1]} ({alarm[2]})"
    print(f"{said}; {result['status']}: {result['reason']}")
    print(f"spilled {result['spilled_ml']:.0f} ml; task success: {result['success']}")


if __name__ == "__main__":
    main()
