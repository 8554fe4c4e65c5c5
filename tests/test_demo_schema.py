"""Every key the loaders accept is documented in docs/scenarios.md, and every file loads."""

from pathlib import Path

import pytest

from demo.config.scenario import load_scenario
from demo.config.schema import all_field_names
from demo.config.task import load_task

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "docs" / "scenarios.md").read_text()


def test_every_field_is_documented():
    missing = sorted(name for name in all_field_names() if f"`{name}`" not in README)
    assert not missing


SCENARIOS = sorted(p for p in (REPO / "scenarios").glob("*/*.yaml") if p.parent.name != "tasks")


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_every_scenario_file_loads_with_its_task(path):
    scenario = load_scenario(path)
    task = load_task(scenario.task, relative_to=path)
    assert scenario.name.startswith(task.name)
    if scenario.anomaly is not None:
        assert path.stem.startswith(scenario.anomaly.type)  # a variant: glass_moved_mid_pour
