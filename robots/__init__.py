"""Everything PyBullet: world, Panda, impedance control, wrist sensor, camera, kinematics,
task worlds, anomaly injection and ground truth."""

import os
import sys


def _import_pybullet_quietly() -> None:
    """Import pybullet with its build-time banner (printed by C code on fd 2) silenced.

    The banner would otherwise precede every one-line error message of the CLI.
    """
    if "pybullet" in sys.modules:
        return
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        import pybullet  # noqa: F401  (in here: fd 2 is silenced around this import only)
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


_import_pybullet_quietly()
