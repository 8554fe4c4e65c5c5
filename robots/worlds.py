"""Imports every task world so that it registers itself (see :mod:`robots.registry`)."""

from __future__ import annotations

import importlib

WORLD_MODULES = ("robots.pouring", "robots.box_grasping")


def load_all() -> None:
    """Import the world packages that exist; each registers its world and anomalies."""
    for name in WORLD_MODULES:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name != name:  # a real missing dependency inside the package
                raise
