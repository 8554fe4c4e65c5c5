"""The camera's decimated Panda: same physics as the original, a fraction of the triangles."""

from __future__ import annotations

import hashlib
import json
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as pb
import pybullet_data
import pytest

from robots.panda import resolve_urdf
from robots.visual_model import ASSET_DIR, camera_urdf, write_temp_copy

PANDA = resolve_urdf("franka_panda/panda.urdf")
MANIFEST = json.loads((ASSET_DIR / "manifest.json").read_text())


def _triangles(path: Path) -> int:
    return sum(1 for line in path.read_text().splitlines() if line.startswith("f "))


def _visual_triangles(urdf: str) -> int:
    """Triangles of all the URDF's visual meshes (paths absolute or relative to the URDF)."""
    base = Path(urdf).parent
    meshes = ET.parse(urdf).getroot().iterfind(".//visual/geometry/mesh")
    return sum(_triangles(base / m.get("filename").removeprefix("package://")) for m in meshes)


@pytest.fixture
def client():
    c = pb.connect(pb.DIRECT)
    yield c
    pb.disconnect(c)


def test_manifest_matches_the_installed_meshes():
    """Each decimated part comes from the pybullet_data mesh it names (same SHA-1), so an update
    of pybullet_data's Panda is noticed, not silently drawn with stale parts."""
    visual = Path(pybullet_data.getDataPath()) / "franka_panda" / "meshes" / "visual"
    for name, mesh in MANIFEST["meshes"].items():
        assert hashlib.sha1((visual / name).read_bytes()).hexdigest() == mesh["source_sha1"], name
        for part in mesh["parts"]:
            assert _triangles(ASSET_DIR / part["file"]) == part["triangles"]


def test_camera_urdf_draws_under_a_tenth_of_the_triangles():
    full, low = _visual_triangles(PANDA), _visual_triangles(camera_urdf(PANDA))
    assert full > 100_000
    assert low < full / 10


def test_camera_urdf_has_the_same_dynamics(client):
    """Visuals only: masses, inertias and joints are the original's, so the mass matrix and the
    gravity torques agree to the last digit at a posture."""
    bodies = [
        pb.loadURDF(
            path, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
        )
        for path in (PANDA, camera_urdf(PANDA))
    ]
    q = [0.1, -0.4, 0.2, -2.0, 0.1, 1.7, 0.7, 0.02, 0.02]
    zeros = [0.0] * 9
    m = [np.array(pb.calculateMassMatrix(b, q, physicsClientId=client)) for b in bodies]
    g = [
        np.array(pb.calculateInverseDynamics(b, q, zeros, zeros, physicsClientId=client))
        for b in bodies
    ]
    assert pb.getNumJoints(bodies[0], physicsClientId=client) == pb.getNumJoints(
        bodies[1], physicsClientId=client
    )
    np.testing.assert_array_equal(m[0], m[1])
    np.testing.assert_array_equal(g[0], g[1])


def test_camera_urdf_keeps_the_arm_in_three_paints(client):
    """The white shells, grey covers and the dark cover of link 5 stay as plain colours."""
    body = pb.loadURDF(camera_urdf(PANDA), useFixedBase=True, physicsClientId=client)
    colours = {
        tuple(np.round(v[7][:3], 1)) for v in pb.getVisualShapeData(body, physicsClientId=client)
    }
    greys = sorted({c[0] for c in colours if c[0] == c[1]})
    assert greys[0] <= 0.3 and greys[-1] == 1.0 and any(0.4 <= x <= 0.6 for x in greys)


def test_concurrent_writers_of_one_copy_all_get_the_whole_file(tmp_path, monkeypatch):
    """Workers that start together write the same copy: none may fail, none read half a file
    (one shared temporary name made the later renames fail, demo.recheck_vlm_expert's
    two workers on box grasping)."""
    import threading

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    text = "<robot name='r'>" + "x" * 200_000 + "</robot>"
    for round_ in range(10):
        barrier = threading.Barrier(8)
        results, errors = [], []

        def write(stem, barrier=barrier, results=results, errors=errors):
            barrier.wait()
            try:
                results.append(Path(write_temp_copy(text, stem)).read_text())
            except Exception as err:  # noqa: BLE001 - the test reports any failure
                errors.append(err)

        threads = [threading.Thread(target=write, args=(f"copy{round_}",)) for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert not errors, errors
        assert results == [text] * 8
    assert not list(tmp_path.glob("*.tmp"))  # no temporary file left behind
