"""What an episode drew for the camera: colours within the scenario's jitter, a reproducible
light."""

import numpy as np
import pytest

from demo.run.rollout import load_inputs
from robots.pouring.config import PouringConfig
from tools.scene_draws import episode_draws, main

NOMINAL = "scenarios/pouring/nominal.yaml"
LIGHTING = "scenarios/heldout/pouring/lighting.yaml"


def test_each_episode_draws_its_glass_colour_within_the_scenarios_jitter_and_repeats_it():
    taught = np.array(PouringConfig().glass_rgb)
    dev, test = (load_inputs(NOMINAL, need_models=False, split=s) for s in ("dev", "test"))
    wide_inputs = load_inputs(LIGHTING, need_models=False, split="dev")
    nominal = [episode_draws(dev, e)["colours"]["glass"] for e in range(3)]
    wide = [episode_draws(wide_inputs, e)["colours"]["glass"] for e in range(3)]
    # colour_jitter 0.1 and 0.3 per channel (clipped to 0-1)
    assert all(np.abs(np.array(c) - taught).max() <= 0.1 + 1e-6 for c in nominal)
    assert all(np.abs(np.array(c) - taught).max() <= 0.3 + 1e-6 for c in wide)
    assert max(np.abs(np.array(c) - taught).max() for c in wide) > 0.1
    assert episode_draws(dev, 1) == episode_draws(dev, 1)
    assert episode_draws(dev, 1) != episode_draws(test, 1)


def test_the_command_prints_one_row_per_episode_and_refuses_a_bad_reference(capsys):
    assert main([NOMINAL, "--episodes", "2", "--near", "1,0.55,0.05"]) == 0
    rows = [r for r in capsys.readouterr().out.splitlines() if "glass (" in r]
    assert len(rows) == 2 and "d=" in rows[0] and "light (" in rows[0]
    with pytest.raises(SystemExit) as err:
        main([NOMINAL, "--near", "1,0.5"])
    assert err.value.code == 2
