"""The pouring world's action-state labels for training the VLM, from simulator state only.

:func:`vlm_label` is :meth:`robots.pouring.world.PouringWorld.vlm_label`; the thresholds are what
a camera can tell apart.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from robots.camera import Camera
from robots.pouring.liquid import ML

if TYPE_CHECKING:  # for annotations only: the world imports this module
    from robots.pouring.world import PouringWorld

LABEL_ABOVE_GLASS = 0.10  # m: TCP within this horizontal distance of the glass axis ...
LABEL_ABOVE_RIM = 0.10  # m: ... and this high above the rim: "above the glass"
LABEL_POURED_ML = 100.0  # ml in the glass: juice visibly poured
# No label for "the glass moved": one frame cannot show where a glass stood before. A moved
# glass violates the pour's precondition only where the bottle is not aimed at it (the aim rule
# below), which the frame does show. Labelling every frame after a move `unsatisfied` (more than
# 2 cm from where the glass first stood) teaches the VLM "a glass off its usual spot": a VLM so
# trained calls a glass found again after a retreat `unsatisfied` for the whole wait (recovery
# resumes no glass_moved episode, 0 of 20) and stops half the nominal pours at a glass placed
# 6 cm further away.
# Pixels of puddle markers a frame must show for its spill to count as seen: a third of one
# marker (a 2.8 cm disc on the table covers 13 px of the 80 px pouring camera when nothing hides
# it, tests/test_pouring_labels.py). Without this rule a third of the frames after a drip or a
# push's splash, which show no marker at all (the bottle, the arm or the glass in front), would
# be labelled ``unsatisfied``, and a VLM trained on them learns to guess it at the end of good
# pours.
LABEL_SPILL_PIXELS = 4
# The pour's precondition, checked once the bottle is tilted this far (nominal pours reach
# 45 deg about 2 s before the juice flows) ...
LABEL_AIM_TILT_DEG = 45.0
# ... the bottle's mouth over the near side of the opening: along the pour direction at
# most at the glass axis and at least 7 cm before it, at most 4 cm (the inner radius) to the
# side. Nominal pours keep the mouth 2.9-5.1 cm before the axis and within 1.5 cm sideways; an
# overshot target of 7-10 cm puts it 2-5 cm past the axis.
LABEL_AIM_ALONG = (-0.07, 0.0)  # m
# Where spilling starts is nearer than that limit: the stream leaves the mouth moving forward
# and lands beyond it. Pour targets beyond the glass (a bottle 75-85 % full, tilt 45 deg and
# more): 1 cm (mouth at most 1.9 cm before the axis) spilled nothing; 1.5 cm (1.4 cm) nothing
# in two DMP executions, 0.5 ml with the reference motion; 2 cm (0.9 cm) 10-28 ml; 3 cm 95-195
# ml (tests/test_pouring_labels.py). The aim rule does not use this nearer limit: with it (and
# 2-10 cm overshoots in the VLM's data) subtle overshoots are prevented more often (12 of 20
# against 5 of 20) but the VLM alone alarms in 17 of 48 nominal pours (1 of 50 with
# LABEL_AIM_ALONG): 1.4 cm between a good pour and the limit is 2 pixels of the 80 px camera.
SPILL_ONSET_ALONG = -0.015  # m
LABEL_AIM_ACROSS = 0.04  # m


def mouth_offset(world: PouringWorld) -> tuple[float, float]:
    """Where the bottle's mouth is over the glass (m): ``(along, across)``.

    ``along``: the mouth centre's horizontal offset from the glass axis along the pour
    direction (the bottle axis projected on the table, positive beyond the axis);
    ``across``: its distance from that line. Both 0 for an upright bottle over the axis.
    """
    _, axis, mouth = world.bottle_axis_and_mouth()
    rel = mouth[:2] - world.glass_base[:2]
    norm = float(np.linalg.norm(axis[:2]))
    if norm < 1e-9:  # upright: no pour direction
        return 0.0, float(np.linalg.norm(rel))
    forward = axis[:2] / norm
    return float(rel @ forward), float(abs(rel[0] * forward[1] - rel[1] * forward[0]))


def aimed_at_glass(world: PouringWorld) -> bool:
    """The pour's precondition: untilted, or the mouth over the near side of the opening."""
    if np.degrees(world.flow.tilt) < LABEL_AIM_TILT_DEG:
        return True
    along, across = mouth_offset(world)
    lo, hi = LABEL_AIM_ALONG
    return lo <= along <= hi and across <= LABEL_AIM_ACROSS


def vlm_label(
    world: PouringWorld, skill: str, progress: float, camera: Camera | None = None
) -> str | None:
    """Action state for the VLM's training labels, from simulator state only, for a frame of
    ``camera`` (default: the monitor's).

    * ``unsatisfied``: juice was spilled (any particle outside the glass) and the frame shows
      it (at least ``LABEL_SPILL_PIXELS`` puddle pixels, :meth:`PouringWorld.spill_pixels`): a
      condition of pouring is violated. Where the glass stands is not judged, only whether the
      bottle pours into it (the aim rule below): a glass a person slid away is ``unsatisfied``
      once the bottle tilts over the place it left. A spill the frame does not show gives
      None (the frame is left out of training) unless the aim rule below says
      ``unsatisfied``.
    * ``approach``: ``effect`` once the TCP is within 10 cm (horizontally) of the glass
      axis and more than 10 cm above its rim, else ``pre``. An overshot target leaves
      the bottle beside the glass: still ``pre``.
    * ``pour``: ``unsatisfied`` while the bottle is tilted 45 deg or more and its mouth is
      not over the near side of the glass opening (:func:`aimed_at_glass`; an overshot
      target or a push puts it elsewhere: the pour's precondition is violated before
      anything spills); else ``effect`` once the glass holds at least 100 ml, else
      ``pre``. An empty bottle never gets to ``effect``.
    """
    spill_hidden = False
    if world.spilled():
        if world.spill_pixels(camera) >= LABEL_SPILL_PIXELS:
            return "unsatisfied"
        spill_hidden = True
    if skill == "approach":
        tcp, _ = world.robot.tcp_pose()
        horizontal = float(np.linalg.norm(tcp[:2] - world.glass_base[:2]))
        rim = world.glass_base[2] + world.glass_geometry.height
        above = horizontal < LABEL_ABOVE_GLASS and tcp[2] > rim + LABEL_ABOVE_RIM
        state = "effect" if above else "pre"
    elif not aimed_at_glass(world):
        return "unsatisfied"
    else:
        state = "effect" if world.flow.glass_volume / ML >= LABEL_POURED_ML else "pre"
    return None if spill_hidden else state
