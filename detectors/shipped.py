"""Where the shipped data lives: the scenario and task files and the trained models.

In a checkout they are the repository's ``scenarios/`` and ``models/`` folders. An installed
package (``pip install .`` or the wheel) carries the same folders as package data under
``moe_demo_data/`` beside the code packages (the mapping is in ``pyproject.toml``). This module
is the one place that knows both. It sits in the lowest layer so that the monitor
(``Monitor.from_directory("pouring")``), the scenario loader and the examples all find the same
files, from any working directory.
"""

from __future__ import annotations

from pathlib import Path

KINDS = ("scenarios", "models")
DATA_PACKAGE = "moe_demo_data"  # the installed folder that holds the shipped data

_ROOT = Path(__file__).resolve().parents[1]  # the checkout, or site-packages when installed


def shipped_dir(kind: str) -> Path:
    """The folder of shipped ``scenarios`` or ``models``.

    Raises:
        ValueError: ``kind`` is neither.
        FileNotFoundError: Neither a checkout nor an installed package holds it (a broken
            install); the message says how to reinstall.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown kind of shipped data {kind!r}; valid: {', '.join(KINDS)}")
    checkout = _ROOT / kind
    if (_ROOT / "pyproject.toml").is_file() and checkout.is_dir():
        return checkout
    installed = _ROOT / DATA_PACKAGE / kind
    if installed.is_dir():
        return installed
    raise FileNotFoundError(
        f"no shipped {kind} found (looked in {checkout} and {installed}); reinstall the "
        "package with `pip install moe-demo` or run from a checkout"
    )


def shipped_path(kind: str, name: str | Path) -> Path:
    """Where ``name`` would stand among the shipped ``kind`` (it may not exist: check before
    loading); a leading ``kind/`` is dropped, so ``models/pouring`` and ``pouring`` agree."""
    parts = Path(name).parts
    return shipped_dir(kind).joinpath(*(parts[1:] if parts[:1] == (kind,) else parts))


def resolve_model_dir(directory: str | Path) -> Path:
    """A model directory by its path, else a shipped task's by its name: ``"pouring"`` (or
    ``"models/pouring"`` from a folder that has no such directory).

    Raises:
        FileNotFoundError: Neither; the message lists the shipped tasks.
    """
    path = Path(directory)
    if path.is_dir():
        return path
    shipped = shipped_path("models", path)
    if shipped.parent == shipped_dir("models") and shipped.is_dir():
        return shipped
    raise FileNotFoundError(
        f"{directory}: no such model directory, nor a shipped task (shipped: "
        f"{', '.join(shipped_tasks())}); train one with `moe-demo train TASK`"
    )


def shipped_tasks() -> list[str]:
    """The task names that have shipped models."""
    return sorted(p.name for p in shipped_dir("models").iterdir() if (p / "monitor.json").is_file())
