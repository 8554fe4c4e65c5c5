"""Run ``python -m tools.scene_draws SCENARIO [--first-episode K] [--episodes N] [--split S]``
when the monitor misjudges some episodes of a scenario and you want to know what those
episodes have in common in what the camera sees: it lists each episode's drawn object colours
and light direction (e.g. the VLM's false alarms under held-out colours come with glasses
tinted towards the juice's orange).

Builds each episode's world (no simulation, no models) and prints, per episode, every task
object's colour (RGB of its first visual shape, 0-1) and the camera's light direction (base
frame), with each colour's distance to a reference (``--near R,G,B``, e.g. the juice's
1,0.55,0.05) if given.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
import pybullet as pb

from demo.run.rollout import RunInputs, build_world, episode_rng, load_inputs


def episode_draws(inputs: RunInputs, episode: int) -> dict:
    """``{"light": (x, y, z), "colours": {object name: (r, g, b)}}`` of one episode's world
    (``inputs``: :func:`demo.run.rollout.load_inputs` of the scenario, models not needed)."""
    rng = episode_rng(inputs.scenario, episode)
    with build_world(inputs.scenario, inputs.task, rng) as world:
        colours = {}
        for name, body in world.robot.objects.items():
            shapes = pb.getVisualShapeData(body, physicsClientId=world.world.client)
            if shapes:  # a frame marker (pour_target, box_target) has none
                colours[name] = tuple(float(c) for c in shapes[0][7][:3])
        camera = world.robot.camera
        light = None if camera is None else tuple(float(v) for v in camera.light_direction)
    return {"light": light, "colours": colours}


def _row(episode: int, draws: dict, near: np.ndarray | None) -> str:
    parts = [f"{episode:5d}"]
    for name, rgb in draws["colours"].items():
        text = f"{name} ({', '.join(f'{c:.2f}' for c in rgb)})"
        if near is not None:
            text += f" d={np.linalg.norm(np.asarray(rgb) - near):.2f}"
        parts.append(text)
    if draws["light"] is not None:
        parts.append(f"light ({', '.join(f'{v:.2f}' for v in draws['light'])})")
    return "  ".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.scene_draws", description=__doc__)
    parser.add_argument("scenario", help="scenario YAML file")
    parser.add_argument("--first-episode", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--split", choices=("dev", "test"), default=None)
    parser.add_argument("--near", default=None, help="R,G,B (0-1): print each colour's distance")
    args = parser.parse_args(argv)
    near = None
    if args.near is not None:
        near = np.array([float(v) for v in args.near.split(",")])
        if near.shape != (3,):
            parser.error(f"--near {args.near!r}: give three numbers, e.g. 1,0.55,0.05")
    inputs = load_inputs(args.scenario, need_models=False, split=args.split)
    for episode in range(args.first_episode, args.first_episode + args.episodes):
        print(_row(episode, episode_draws(inputs, episode), near))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
