"""Cartesian dynamical movement primitives (position + unit-quaternion orientation).

Notation (SI units; quaternions ``(x, y, z, w)``, see :mod:`skills.quaternion`):
    ``y`` (m) position, ``q`` orientation, ``z = tau dy/dt`` (m), ``eta = tau omega`` (rad)
    scaled linear and angular velocity, ``g``/``q_g`` goal, ``s`` phase, ``tau`` (s) the nominal
    duration. The DMP lives in a frame ``F`` (the skill's object frame, or the base frame); its
    state is integrated in ``F`` and :meth:`CartesianDMP.step` returns it in the base frame.

Parts, one idea each:
    :mod:`~skills.dmp.parameters`   hyperparameters and fitted parameters (frozen), the basis
    :mod:`~skills.dmp.fitting`      demonstrations, and the regression that learns parameters
    :mod:`~skills.dmp.state`        the run state of one execution, and its base-frame output
    :mod:`~skills.dmp.integration`  canonical and transformation systems, phase stopping
    :mod:`~skills.dmp.file_format`  the parameters as plain data (``dmps.json``) and back
    :mod:`~skills.dmp.cartesian`    :class:`CartesianDMP`, which composes them

References:
    A. J. Ijspeert, J. Nakanishi, H. Hoffmann, P. Pastor, S. Schaal, "Dynamical movement
    primitives: learning attractor models for motor behaviors", Neural Computation 25, 2013.
    A. Ude, B. Nemec, T. Petric, J. Morimoto, "Orientation in Cartesian space dynamic movement
    primitives", ICRA 2014.
"""

from skills.dmp.cartesian import CartesianDMP, NotFittedError
from skills.dmp.file_format import FORMAT_VERSION
from skills.dmp.fitting import Demonstration
from skills.dmp.parameters import DMPHyperparameters, DMPParameters
from skills.dmp.state import DMPState

__all__ = [
    "FORMAT_VERSION",
    "CartesianDMP",
    "DMPHyperparameters",
    "DMPParameters",
    "DMPState",
    "Demonstration",
    "NotFittedError",
]
