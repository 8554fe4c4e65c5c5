"""The passive box gripper on the Panda flange: geometry, URDF generation and materialisation.

Gripper frame ``G`` (link ``gripper_body``, fixed to ``panda_link8`` by ``gripper_mount_joint``,
which carries the wrist F/T sensor): ``z_G`` along the flange axis (down in the vertical
configuration), ``x_G`` towards the box wall, origin at the flange face. Sizes in m::

        x_G ->            housing  x in [-0.03, 0.02], z in [0, 0.11]
     +--------+  ||       slides   two prismatic joints at y = +-0.045 along -z_G (q >= 0 is
     |housing |  ||                pushed up into the housing), rod x in [0.021, 0.031],
     |        |  ||                foot x in [0.021, 0.055], foot bottom at z = 0.11 - q
     |        |==++  <- foot       hook     rigid lock at y in [-0.025, 0.025] on the housing's
     +--------+==     <- hook              lower front, x in [0.02, 0.04], z in [0.105, 0.115]
                                  TCP      ``gripper_tcp``: hook tip, top edge (0.04, 0, 0.105)

The slides are passive: the task world applies the spring force ``F = -k (q - q0) - c dq`` each
physics step (``q0 < 0`` gives a preload against the lower joint limit). The box's rim (a lip on
its side wall) is clamped between the feet (spring-loaded, from above) and the hook (from below)
in the locked configuration.

The arm part is pybullet_data's ``franka_panda/panda.urdf`` up to the flange (``panda_link8``);
its meshes stay in pybullet_data. The committed asset keeps the original ``package://meshes/``
references, which PyBullet resolves relative to the URDF's own directory only, so
:func:`materialise_urdf` writes a copy with absolute mesh paths of the installed pybullet_data
to the temp directory at run time (portable across clones and virtual environments).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pybullet_data

from robots.visual_model import write_temp_copy

ASSET = Path(__file__).resolve().parents[1] / "assets" / "box_grasping" / "panda_box_gripper.urdf"
ASSET_NAME = "box_grasping/panda_box_gripper.urdf"

TCP_LINK = "gripper_tcp"
SENSOR_JOINT = "gripper_mount_joint"
SLIDE_JOINTS = ("slide_left_joint", "slide_right_joint")
GRIPPER_LINK = "gripper_body"

# Geometry in G (m): what the world's lock test and the keyframes rely on.
HOOK_TIP_X = 0.04
HOOK_TOP_Z = 0.105
HOOK_HALF_WIDTH = 0.025
HOUSING_FRONT_X = 0.02
FOOT_BOTTOM_Z = 0.11  # at q = 0
FOOT_TIP_X = 0.055
SLIDE_Y = 0.045
SLIDE_TRAVEL = 0.04

_KEEP_UNTIL = "panda_link8"
_DROP = {
    "panda_hand",
    "panda_leftfinger",
    "panda_rightfinger",
    "panda_grasptarget",
    "panda_hand_joint",
    "panda_finger_joint1",
    "panda_finger_joint2",
    "panda_grasptarget_hand",
}


def _box(parent: ET.Element, tag: str, centre, size, rgba=None) -> None:
    el = ET.SubElement(parent, tag)
    ET.SubElement(el, "origin", xyz=" ".join(f"{v:g}" for v in centre), rpy="0 0 0")
    geom = ET.SubElement(el, "geometry")
    ET.SubElement(geom, "box", size=" ".join(f"{v:g}" for v in size))
    if rgba is not None:
        mat = ET.SubElement(el, "material", name=f"m{abs(hash(tuple(rgba))) % 10000}")
        ET.SubElement(mat, "color", rgba=" ".join(f"{v:g}" for v in rgba))


def _link(robot: ET.Element, name: str, mass: float, com, inertia: float, boxes) -> None:
    link = ET.SubElement(robot, "link", name=name)
    inert = ET.SubElement(link, "inertial")
    ET.SubElement(inert, "origin", xyz=" ".join(f"{v:g}" for v in com), rpy="0 0 0")
    ET.SubElement(inert, "mass", value=f"{mass:g}")
    ET.SubElement(
        inert,
        "inertia",
        ixx=f"{inertia:g}",
        iyy=f"{inertia:g}",
        izz=f"{inertia:g}",
        ixy="0",
        ixz="0",
        iyz="0",
    )
    for centre, size, rgba in boxes:
        _box(link, "visual", centre, size, rgba)
        _box(link, "collision", centre, size)


def _joint(
    robot: ET.Element, name: str, kind: str, parent: str, child: str, xyz, rpy: str = "0 0 0"
) -> ET.Element:
    """A joint of ``kind`` from link ``parent`` to ``child`` at origin ``xyz``, ``rpy``."""
    j = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    ET.SubElement(j, "origin", xyz=" ".join(f"{v:g}" for v in xyz), rpy=rpy)
    return j


def _moving(joint: ET.Element, axis, limit: dict[str, float]) -> None:
    """Give a moving ``joint`` its ``axis``, ``limit`` and no damping or friction."""
    ET.SubElement(joint, "axis", xyz=" ".join(f"{v:g}" for v in axis))
    ET.SubElement(joint, "limit", **{k: f"{v:g}" for k, v in limit.items()})
    ET.SubElement(joint, "dynamics", damping="0", friction="0")


def generate(panda_urdf: str | Path) -> str:
    """The gripper URDF text from pybullet_data's ``franka_panda/panda.urdf``."""
    tree = ET.parse(panda_urdf)
    robot = tree.getroot()
    robot.set("name", "panda_box_gripper")
    for el in list(robot):
        if el.get("name") in _DROP:
            robot.remove(el)
    grey, dark, orange = (0.55, 0.57, 0.6, 1.0), (0.2, 0.2, 0.22, 1.0), (0.95, 0.55, 0.1, 1.0)
    # Mounted like the Franka hand (-45 deg about the flange axis): x_G, y_G match the hand's.
    mount_rpy = "0 0 -0.785398163397"
    _joint(robot, SENSOR_JOINT, "fixed", _KEEP_UNTIL, GRIPPER_LINK, (0, 0, 0), mount_rpy)
    _link(
        robot,
        GRIPPER_LINK,
        0.6,
        (-0.005, 0, 0.055),
        1.5e-3,
        [
            ((-0.005, 0.0, 0.055), (0.05, 0.12, 0.11), grey),  # housing
            ((0.03, 0.0, 0.11), (0.02, 2 * HOOK_HALF_WIDTH, 0.01), dark),  # lock hook
        ],
    )
    for name, side in zip(SLIDE_JOINTS, (1.0, -1.0), strict=True):
        link = name.replace("_joint", "")
        slide = _joint(robot, name, "prismatic", GRIPPER_LINK, link, (0, side * SLIDE_Y, 0))
        _moving(
            slide,
            axis=(0, 0, -1),
            limit={"lower": 0.0, "upper": SLIDE_TRAVEL, "effort": 1000.0, "velocity": 2.0},
        )
        _link(
            robot,
            link,
            0.05,
            (0.03, 0, 0.08),
            2e-5,
            [
                ((0.026, 0.0, 0.06), (0.01, 0.016, 0.08), orange),  # rod
                ((0.038, 0.0, 0.105), (0.034, 0.02, 0.01), orange),  # foot
            ],
        )
    _joint(robot, "gripper_tcp_joint", "fixed", GRIPPER_LINK, TCP_LINK, (HOOK_TIP_X, 0, HOOK_TOP_Z))
    tcp = ET.SubElement(robot, "link", name=TCP_LINK)
    inert = ET.SubElement(tcp, "inertial")
    ET.SubElement(inert, "mass", value="0")
    ET.SubElement(inert, "inertia", ixx="0", iyy="0", izz="0", ixy="0", ixz="0", iyz="0")
    ET.indent(tree)
    header = (
        '<?xml version="1.0"?>\n<!-- Generated by robots/box_grasping/gripper.py from '
        "pybullet_data franka_panda/panda.urdf; do not edit. Load via materialise_urdf(). -->\n"
    )
    return header + ET.tostring(robot, encoding="unicode") + "\n"


def materialise_urdf() -> str:
    """Path of a loadable copy of the asset with absolute pybullet_data mesh paths.

    The copy's name carries a hash of its content (:func:`robots.visual_model.write_temp_copy`).
    """
    meshes = Path(pybullet_data.getDataPath()) / "franka_panda" / "meshes"
    text = ASSET.read_text().replace("package://meshes/", f"{meshes.as_posix()}/")
    return write_temp_copy(text, "moe_demo_panda_box_gripper")


def main() -> None:
    """Regenerate the committed asset: ``python -m robots.box_grasping.gripper``."""
    ASSET.write_text(generate(Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"))
    print(f"wrote {ASSET}")


if __name__ == "__main__":
    main()
