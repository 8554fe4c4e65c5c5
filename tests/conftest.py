"""Tests marked ``needs_models`` run the shipped models; without them they are skipped."""

from pathlib import Path

import pytest

MODELS = Path(__file__).resolve().parents[1] / "models"


def pytest_collection_modifyitems(config, items):
    missing = [t for t in ("pouring", "box_grasping") if not (MODELS / t / "vlm.pt").exists()]
    if not missing:
        return
    skip = pytest.mark.skip(reason=f"no trained models for {', '.join(missing)} (moe-demo train)")
    for item in items:
        if "needs_models" in item.keywords:
            item.add_marker(skip)
