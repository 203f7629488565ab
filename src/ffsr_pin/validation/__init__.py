"""Physical and structural validity checks for robot descriptions and inputs.

Robot descriptions, in the order :meth:`ffsr_pin.SpaceRobot.from_urdf` applies them:

* :func:`check_urdf_file` (:func:`check_urdf_text` for XML text held in memory)
  reads the URDF with the standard XML parser before Pinocchio sees it and
  refuses, with a message naming the file (and the joint or link), what
  Pinocchio would crash on, misread or report only on stderr: a missing file
  or a directory, an empty file, a file not in UTF-8 (the only encoding
  urdfdom reads), malformed XML, a non-URDF root, links and joints that are
  not one tree (:func:`tree_problems`: a kinematic loop or a joint naming one
  link as parent and child makes Pinocchio recurse until the process dies), a
  physical number that is not finite or out of its range
  (:func:`number_problems`: a negative mass, damping, friction, effort or
  velocity limit, a lower limit above the upper one), a zero or underflowing
  joint axis (it aborts the process inside Pinocchio's C++).
* :func:`check_model_joints` refuses a built model that Pinocchio's C++ would
  abort on (a non-unit joint axis), that the free-floating plant cannot
  simulate (a ``JointModelMimic``) or whose joint numbers are unphysical
  (negative damping or friction, negative effort or velocity limits, a lower
  position limit above the upper one); it runs on every model, also one built
  by hand with the Pinocchio API.
* :func:`check_model_inertias` checks the bodies of the built model, i.e.
  after fixed joints have been merged, because they are what the dynamics
  uses: every moving body needs a positive mass and a positive-definite
  rotational inertia obeying the triangle inequality. Every bad body is
  reported, with the links merged into it.
* :func:`link_inertia_problems` lists the links whose own ``<inertial>`` is
  unphysical before merging (a massless sensor or a rank-1 inertia on a fixed
  joint is common in real robots); :func:`warn_link_inertias` turns them into
  one :class:`~ffsr_pin.exceptions.RobotDescriptionWarning` when the merged
  bodies are physical.

:func:`as_vector` is the single gate for array arguments (shape, finiteness).
"""


# One module per concept, each importing only those below it: vectors (array arguments), inertia (one body's
# physics), frames (frame arguments), urdf_tree and urdf_numbers (a URDF's structure and numbers), urdf_file
# (reading a URDF: both, in one error), model_checks (a built Pinocchio model). Every name of the former module
# validation.py is here.

from .frames import frame_index, robot_frames
from .inertia import TRIANGLE_RTOL, check_inertia, inertia_problem
from .model_checks import UNIT_AXIS_TOLERANCE, body_names, check_model_inertias, check_model_joints, merged_links
from .urdf_file import URDF_TEXT_LABEL, check_urdf_file, check_urdf_text, is_urdf_text, require_file
from .urdf_numbers import link_inertia_problems, number_problems, warn_link_inertias
from .urdf_tree import (
    MIN_AXIS_NORM,
    PINOCCHIO_FRAME_NAMES,
    URDF_JOINT_TYPES,
    Mimic,
    axis_problems,
    mimic_joints,
    tree_problems,
)
from .vectors import as_matrix_gain, as_vector, is_checked_vector

__all__ = [
    "MIN_AXIS_NORM", "PINOCCHIO_FRAME_NAMES", "TRIANGLE_RTOL", "UNIT_AXIS_TOLERANCE", "URDF_JOINT_TYPES",
    "URDF_TEXT_LABEL", "Mimic", "as_matrix_gain", "as_vector", "axis_problems", "body_names", "check_inertia",
    "check_model_inertias", "check_model_joints", "check_urdf_file", "check_urdf_text", "frame_index",
    "inertia_problem", "is_checked_vector", "is_urdf_text", "link_inertia_problems", "merged_links", "mimic_joints",
    "number_problems", "require_file", "robot_frames", "tree_problems", "warn_link_inertias",
]
