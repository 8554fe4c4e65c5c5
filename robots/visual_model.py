"""The arm as the camera draws it: decimated copies of the Panda's detailed visual meshes.

PyBullet's CPU renderer (``ER_TINY_RENDERER``) spends a frame's time on triangles, not pixels:
pybullet_data's Panda has 102k triangles in its textured visual meshes. The decimated copies in
``robots/assets/panda_camera`` (made once by :mod:`robots.mesh_decimation`) keep 6.5k of them, in
the arm's three paints as plain colours, and an 80x80 frame of the pouring scene costs a
seventh. The camera-grade model is the default (``RobotConfig.visual``); the shipped VLMs are
trained on its frames, so a scenario that draws the full meshes needs models trained with it.

The copy is a URDF written to the temp directory in which every ``<visual>`` whose mesh has
decimated parts becomes one ``<visual>`` per part (same origin, the part's colour as its
material), with every mesh path made absolute. Inertias, joints and collision shapes are the
original's, so physics does not change.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

ASSET_DIR = Path(__file__).resolve().parent / "assets" / "panda_camera"


def write_temp_copy(text: str, stem: str) -> str:
    """Write ``text`` to ``TMPDIR/{stem}_{hash}.urdf`` (once per content) and return its path.

    The name carries a hash of the content, so concurrent processes write the same file and a
    changed source never reuses a stale copy; the write is atomic (rename), so a concurrent
    reader never sees half a file. Each writer renames a temporary file of its own: with one
    shared name, two workers starting together both wrote it, the first renamed it away and
    the second's rename found nothing (FileNotFoundError).
    """
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"{stem}_{digest}.urdf"
    if not path.exists() or path.read_text() != text:
        fd, tmp = tempfile.mkstemp(prefix=f"{path.stem}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.chmod(tmp, 0o644)  # as a plain write leaves it (mkstemp's file is private)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return str(path)


def _absolute_mesh_path(filename: str, base: Path) -> str:
    """A mesh path as PyBullet resolves it: ``package://`` and relative paths from ``base``."""
    name = filename.removeprefix("package://")
    return name if Path(name).is_absolute() else (base / name).as_posix()


def decimated_visuals(urdf_text: str, base: Path, parts: dict[str, list[dict]]) -> str:
    """URDF text whose mesh visuals named in ``parts`` are replaced by their decimated parts.

    Args:
        urdf_text: The source URDF.
        base: Directory that the source's relative mesh paths are relative to.
        parts: Mesh file name (``link1.obj``) -> its parts (``file``, ``rgba``), as in the
            manifest; the part files are under :data:`ASSET_DIR`.
    """
    robot = ET.fromstring(urdf_text)
    for link in robot.iter("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            name = Path(mesh.get("filename", "")).name
            if "/visual/" not in mesh.get("filename", "") or name not in parts:
                continue
            position = list(link).index(visual)
            link.remove(visual)
            for k, part in enumerate(parts[name]):
                new = copy.deepcopy(visual)
                new.find("geometry/mesh").set("filename", (ASSET_DIR / part["file"]).as_posix())
                for material in new.findall("material"):
                    new.remove(material)
                material = ET.SubElement(new, "material", name=f"camera_{Path(part['file']).stem}")
                ET.SubElement(material, "color", rgba=" ".join(f"{x:g}" for x in part["rgba"]))
                link.insert(position + k, new)
    for mesh in robot.iter("mesh"):
        mesh.set("filename", _absolute_mesh_path(mesh.get("filename", ""), base))
    return ET.tostring(robot, encoding="unicode") + "\n"


def camera_urdf(path: str) -> str:
    """Path of a loadable copy of the URDF at ``path`` (absolute) drawn with the decimated
    meshes; a URDF without the Panda's visual meshes comes back unchanged but for mesh paths."""
    source = Path(path)
    if not source.is_absolute():
        raise ValueError(f"camera_urdf needs an absolute path, got {path!r}")
    manifest = json.loads((ASSET_DIR / "manifest.json").read_text())
    parts = {name: mesh["parts"] for name, mesh in manifest["meshes"].items()}
    text = decimated_visuals(source.read_text(), source.parent, parts)
    return write_temp_copy(text, f"moe_demo_{source.stem}_camera")
