"""moe-demo ood: per-scenario OOD ratios and deciders from episode logs (synthetic logs)."""

import numpy as np
import pytest

from demo.analysis.ood import ood_summary, ood_table


def _log(path, ood, vlm_c, gmr_c):
    np.savez(path, **{"vlm/ood": ood, "vlm/confidence": vlm_c, "gmr/confidence": gmr_c})


def test_the_ratios_and_deciders_of_closed_runs_per_scenario(tmp_path):
    n = 100
    ood = np.linspace(0.0, 3.0, n)  # a third of the ticks past 2: the VLM's confidence is gone
    vlm_c = np.where(ood >= 2.0, 0.0, 0.9)
    _log(tmp_path / "pour_moved_test_ep000_retreat.npz", ood, vlm_c, np.full(n, 0.7))
    # The open-loop twin is not a monitored run: left out.
    _log(tmp_path / "pour_moved_test_ep000_none.npz", np.full(n, 9.0), vlm_c, np.full(n, 0.7))
    _log(tmp_path / "pour_test_ep000_retreat.npz", np.full(n, 0.5), np.full(n, 0.9), np.ones(n))
    # A dev-split log (no split in its name, as a sweep writes them) joins its scenario.
    _log(tmp_path / "pour_ep001_retreat.npz", np.full(n, 0.5), np.full(n, 0.9), np.ones(n))
    rows = {r["scenario"]: r for r in ood_summary(sorted(tmp_path.glob("*.npz")))}
    assert set(rows) == {"pour_moved", "pour"}
    moved = rows["pour_moved"]
    assert moved["runs"] == 1 and moved["ticks"] == n
    assert moved["median"] == pytest.approx(1.5)
    assert moved["past_zero"] == pytest.approx(np.mean(ood >= 2.0))
    assert moved["decided"]["gmr"] == pytest.approx(np.mean(ood >= 2.0))
    assert rows["pour"]["runs"] == 2
    assert rows["pour"]["decided"] == {"gmr": 1.0, "vlm": 0.0}
    assert "pour_moved" in ood_table(list(rows.values()))


def test_the_share_of_ticks_where_the_scene_takes_the_vlms_weight(tmp_path):
    # A moved camera: frames at 0.9 (inside the band's start) in a scene whose running median
    # is 1.5 on 40 of 100 ticks. Logs without the scene ratio (older ones) print "-".
    n = 100
    scene = np.where(np.arange(n) < 60, 0.8, 1.5)
    np.savez(
        tmp_path / "box_moved_test_ep000_retreat.npz",
        **{"vlm/ood": np.full(n, 0.9), "vlm/ood_scene": scene},
    )
    _log(tmp_path / "box_test_ep000_retreat.npz", np.full(n, 0.3), np.full(n, 0.9), np.ones(n))
    rows = {r["scenario"]: r for r in ood_summary(sorted(tmp_path.glob("*.npz")))}
    assert rows["box_moved"]["past_full"] == 0.0
    assert rows["box_moved"]["scene_past_full"] == pytest.approx(0.4)
    assert np.isnan(rows["box"]["scene_past_full"])
    table = ood_table([rows["box_moved"], rows["box"]])
    assert "40.0%" in table.splitlines()[2] and "  -  " in table.splitlines()[3]
