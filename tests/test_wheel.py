"""The installed package runs outside the checkout: the wheel carries the shipped scenarios,
task files and models, and finds them from any folder.

Builds the wheel, installs it without dependencies into a fresh virtual environment that
borrows this environment's packages (a ``.pth`` file: no download), and runs the CLI and the
monitor API from a temporary folder far from the repository.
"""

import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHIPPED = sorted(
    p.relative_to(REPO / "scenarios").as_posix() for p in (REPO / "scenarios").rglob("*.yaml")
)

ONE_SECOND = """
from demo.run.rollout import Harness, build_rollout, load_inputs
from detectors import Monitor

for task in ("pouring", "box_grasping"):
    monitor = Monitor.from_directory(task)  # a shipped task by its name
    assert monitor.expects(), task
inputs = load_inputs("pouring/nominal.yaml")
with build_rollout(
    inputs.scenario, inputs.task, inputs.models, 0, harness=Harness(time_limit=1.0)
) as rollout:
    outcome = rollout.run()
    print(outcome.status, round(rollout.world.time, 3))
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The ``bin/`` of a fresh environment with the project's wheel installed."""
    root = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(root / "dist"), str(REPO)],
        check=True, cwd=root, capture_output=True,
    )  # fmt: skip
    (wheel,) = (root / "dist").glob("moe_demo-*.whl")
    env_dir = root / "env"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    site = subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    # This environment's packages, for the dependencies: appended after the new site-packages,
    # and its own .pth files (the editable install of the checkout) are not run.
    Path(site, "borrowed.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q",
         str(wheel)],
        check=True, capture_output=True,
    )  # fmt: skip
    return env_dir / "bin"


def _run(cmd: list, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_the_wheel_checks_every_shipped_scenario_from_another_folder(installed, tmp_path):
    result = _run([installed / "moe-demo", "check", *SHIPPED], tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.count(": ok") == len(SHIPPED)
    where = _run([installed / "python", "-c", "import demo; print(demo.__file__)"], tmp_path)
    assert str(REPO) not in where.stdout  # the installed copy, not the checkout


def test_the_wheel_runs_a_one_second_episode_with_its_shipped_models(installed, tmp_path):
    result = _run([installed / "python", "-c", ONE_SECOND], tmp_path)
    assert result.returncode == 0, result.stderr
    status, sim_seconds = result.stdout.split()
    assert status == "timeout" and float(sim_seconds) == pytest.approx(1.0, abs=0.06)
