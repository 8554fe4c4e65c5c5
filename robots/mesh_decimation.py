"""Make the camera's low-polygon Panda meshes once: ``python -m robots.mesh_decimation``.

pybullet_data's visual meshes of the Panda (123k triangles) are coloured by a texture atlas;
PyBullet's CPU renderer spends a frame's time on triangles, so the camera draws decimated copies
(:mod:`robots.visual_model`). For each visual mesh this script

1. reads the OBJ (positions, texture coordinates, faces) and gives each face the atlas colour at
   its centroid's texture coordinate;
2. splits the faces by colour into the arm's three paints (white, grey and dark, by luminance:
   the atlas has no colour between them), so that a paint becomes one URDF ``<visual>`` with a
   plain colour and no texture;
3. decimates each paint's surface with quadric error metrics (``fast_simplification``, the
   Garland-Heckbert method) to a fraction of its triangles;
4. writes ``robots/assets/panda_camera/NAME_PAINT.obj`` with area-weighted vertex normals, and
   ``manifest.json`` with each part's file, colour (the paint's mean atlas colour), triangle
   counts and the SHA-1 of its source mesh.

The outputs are committed; ``fast_simplification`` is needed only to remake them (dev extra).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pybullet_data

OUT = Path(__file__).resolve().parent / "assets" / "panda_camera"
MANIFEST = OUT / "manifest.json"
KEEP_FRACTION = 0.06  # of each paint's triangles: 123k -> about 7k for the arm
# Paint -> lowest luminance (0-1) of its atlas colours; the atlas's colours cluster at 1.0 (the
# white shells), 0.4-0.6 (grey joint covers) and 0.2-0.4 (the dark cover of link 5).
PAINTS = (("white", 0.7), ("grey", 0.35), ("dark", 0.0))
MIN_TRIANGLES = 12  # a paint with fewer faces is left out (stray texels at seams)
MIN_KEPT = 150  # triangles kept of a small paint at least: thin decals otherwise break into holes


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions (V, 3), texture coordinates (T, 2), faces' position indices (F, 3) and their
    texture-coordinate indices (F, 3), 0-based; polygons are fanned into triangles."""
    positions, uvs, faces, face_uvs = [], [], [], []
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            positions.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("vt "):
            uvs.append([float(x) for x in line.split()[1:3]])
        elif line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:]]
            v = [int(c[0]) - 1 for c in corners]
            t = [int(c[1]) - 1 if len(c) > 1 and c[1] else -1 for c in corners]
            for k in range(1, len(v) - 1):
                faces.append([v[0], v[k], v[k + 1]])
                face_uvs.append([t[0], t[k], t[k + 1]])
    return np.array(positions), np.array(uvs), np.array(faces), np.array(face_uvs)


def face_colours(uvs: np.ndarray, face_uvs: np.ndarray, atlas: np.ndarray) -> np.ndarray:
    """RGB (F, 3) in 0-1 of the atlas (H, W, 3) at each face's mean texture coordinate
    (OBJ's v runs upwards, image rows downwards)."""
    h, w = atlas.shape[:2]
    uv = uvs[face_uvs].mean(axis=1) % 1.0
    cols = np.clip((uv[:, 0] * w).astype(int), 0, w - 1)
    rows = np.clip(((1.0 - uv[:, 1]) * h).astype(int), 0, h - 1)
    return atlas[rows, cols] / 255.0


def vertex_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (V, 3): the area-weighted mean of the adjacent faces' normals."""
    a, b, c = (positions[faces[:, k]] for k in range(3))
    face_n = np.cross(b - a, c - a)  # length = 2 x area
    normals = np.zeros_like(positions)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0.0, length, 1.0)


def write_obj(path: Path, positions: np.ndarray, faces: np.ndarray, source: str) -> None:
    normals = vertex_normals(positions, faces)
    lines = [f"# decimated from {source} by robots/mesh_decimation.py; do not edit"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in positions]
    lines += [f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in normals]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in faces + 1]
    path.write_text("\n".join(lines) + "\n")


def _compact(positions: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    used, inverse = np.unique(faces, return_inverse=True)
    return positions[used], inverse.reshape(faces.shape)


def decimate_mesh(source: Path, atlas: np.ndarray) -> list[dict]:
    """Write the paints of one visual mesh; returns their manifest entries."""
    import fast_simplification  # optional (the dev extra): only remaking the meshes needs it

    positions, uvs, faces, face_uvs = read_obj(source)
    rgb = face_colours(uvs, face_uvs, atlas)
    luminance = rgb @ np.array([0.299, 0.587, 0.114])
    parts, upper = [], np.inf
    for paint, lower in PAINTS:
        mask = (luminance >= lower) & (luminance < upper)
        upper = lower
        if mask.sum() < MIN_TRIANGLES:
            continue
        p, f = _compact(positions, faces[mask])
        keep = min(1.0, max(KEEP_FRACTION, MIN_KEPT / len(f)))
        p_low, f_low = fast_simplification.simplify(
            p.astype(np.float32), f.astype(np.int32), target_reduction=1.0 - keep
        )
        name = f"{source.stem}_{paint}.obj"
        write_obj(OUT / name, p_low.astype(float), f_low.astype(int), f"{source.name} ({paint})")
        colour = rgb[mask].mean(axis=0)
        parts.append(
            {
                "file": name,
                "rgba": [round(float(x), 3) for x in colour] + [1.0],
                "triangles": int(len(f_low)),
                "source_triangles": int(mask.sum()),
            }
        )
    return parts


def main() -> None:
    import fast_simplification  # optional (the dev extra): its version goes in the manifest

    visual = Path(pybullet_data.getDataPath()) / "franka_panda" / "meshes" / "visual"
    atlas = cv2.imread(str(visual / "colors.png"))[:, :, ::-1].astype(float)
    OUT.mkdir(parents=True, exist_ok=True)
    meshes = {}
    for source in sorted(visual.glob("*.obj")):
        meshes[source.name] = {
            "source_sha1": hashlib.sha1(source.read_bytes()).hexdigest(),
            "parts": decimate_mesh(source, atlas),
        }
    manifest = {
        "generator": "python -m robots.mesh_decimation",
        "source": "pybullet_data franka_panda/meshes/visual",
        "fast_simplification": fast_simplification.__version__,
        "keep_fraction": KEEP_FRACTION,
        "meshes": meshes,
    }
    MANIFEST.write_text(json.dumps(manifest, indent=1) + "\n")
    total = sum(p["triangles"] for m in meshes.values() for p in m["parts"])
    source_total = sum(p["source_triangles"] for m in meshes.values() for p in m["parts"])
    print(f"wrote {len(meshes)} meshes to {OUT}: {source_total} -> {total} triangles")


if __name__ == "__main__":
    main()
