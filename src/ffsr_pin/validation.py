"""Physical and structural validity checks for robot descriptions and inputs.

Two levels:

* :func:`check_urdf_file` reads the URDF with the standard XML parser before
  Pinocchio sees it, so that a missing, empty, malformed or non-URDF file, or a
  link whose own inertial is unphysical, is refused with a message naming the
  file and the link (Pinocchio's parser would print to stderr or raise a
  generic ``ValueError``).
* :func:`check_model_inertias` checks the bodies of a built Pinocchio model,
  i.e. after fixed joints have been merged: every moving body needs a positive
  mass and a positive-definite rotational inertia obeying the triangle
  inequality. A massless link on a fixed joint is therefore legal.

:func:`as_vector` is the single gate for array arguments (shape, finiteness).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from .exceptions import ConfigurationError, InvalidRobotError, NonFiniteError, ShapeError

#: Relative tolerance on the triangle inequality of principal moments.
TRIANGLE_RTOL = 1e-9


def check_inertia(
    mass: float, inertia: np.ndarray, *, what: str, source: str | None = None
) -> None:
    """Refuse an unphysical rigid-body inertia.

    Args:
        mass: body mass [kg]; must be finite and > 0.
        inertia: rotational inertia about the centre of mass, ``(3, 3)`` [kg m^2];
            must be symmetric positive definite with principal moments
            ``I1 <= I2 + I3`` (and permutations).
        what: the name used in messages (link or body name).
        source: the file the body comes from, for messages.
    """
    if not np.isfinite(mass) or mass <= 0.0:
        raise InvalidRobotError(
            f"link {what!r} has mass {mass!r} kg; a moving body needs a finite positive mass",
            source=source,
            item=what,
        )
    inertia = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        raise InvalidRobotError(f"link {what!r} has a non-finite inertia", source=source, item=what)
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(inertia).max())):
        raise InvalidRobotError(f"link {what!r} has a non-symmetric inertia", source=source, item=what)
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0.0:
        raise InvalidRobotError(
            f"link {what!r} has an inertia that is not positive definite "
            f"(principal moments {moments.tolist()} kg m^2)",
            source=source,
            item=what,
        )
    scale = moments.sum()
    if moments[2] > moments[0] + moments[1] + TRIANGLE_RTOL * scale:
        raise InvalidRobotError(
            f"link {what!r} has principal moments {moments.tolist()} kg m^2 that violate "
            "the triangle inequality I3 <= I1 + I2 (no real mass distribution has them)",
            source=source,
            item=what,
        )


def _float_attr(element: ET.Element, key: str, *, link: str, source: str) -> float:
    try:
        return float(element.get(key, "0"))
    except ValueError:
        raise InvalidRobotError(
            f"link {link!r}: attribute {key}={element.get(key)!r} is not a number",
            source=source,
            item=link,
        ) from None


def check_urdf_file(path: str | os.PathLike[str]) -> ET.Element:
    """Check that ``path`` is a readable, well-formed URDF and return its root element.

    Every link that declares an ``<inertial>`` must have a physically valid one
    (see :func:`check_inertia`); links without one are judged later, after
    fixed joints are merged (:func:`check_model_inertias`).

    Raises:
        InvalidRobotError: naming the file and, where one is at fault, the link.
    """
    source = os.fspath(path)
    if not os.path.isfile(source):
        raise InvalidRobotError("no such file", source=source)
    with open(source, "rb") as stream:
        text = stream.read()
    if not text.strip():
        raise InvalidRobotError("the file is empty", source=source)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        raise InvalidRobotError(f"malformed XML: {error}", source=source) from None
    if root.tag != "robot":
        raise InvalidRobotError(
            f"not a URDF: the root element is <{root.tag}>, expected <robot>", source=source
        )
    links = root.findall("link")
    if not links:
        raise InvalidRobotError("the URDF has no <link>", source=source)
    for link in links:
        name = link.get("name", "<unnamed>")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass_el = inertial.find("mass")
        mass = _float_attr(mass_el, "value", link=name, source=source) if mass_el is not None else 0.0
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            inertia = np.zeros((3, 3))
        else:
            v = {k: _float_attr(inertia_el, k, link=name, source=source)
                 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            inertia = np.array([
                [v["ixx"], v["ixy"], v["ixz"]],
                [v["ixy"], v["iyy"], v["iyz"]],
                [v["ixz"], v["iyz"], v["izz"]],
            ])
        if mass == 0.0 and not inertia.any():
            continue  # an explicitly massless frame link; legal if merged into a massive body
        check_inertia(mass, inertia, what=name, source=source)
    return root


def body_names(model: pin.Model) -> list[str]:
    """Name of the body (URDF link) carried by each joint of ``model``, index-aligned.

    Index 0 is ``"universe"``. The body of joint ``j`` is the first BODY frame
    whose parent joint is ``j``; for models without such a frame the joint name
    is used.
    """
    names = [model.names[j] for j in range(model.njoints)]
    found = [False] * model.njoints
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY and not found[frame.parentJoint]:
            names[frame.parentJoint] = frame.name
            found[frame.parentJoint] = True
    return names


def check_model_inertias(model: pin.Model, *, source: str | None = None) -> None:
    """Refuse a model with an unphysical moving body (after fixed joints are merged).

    The body of joint ``j`` (``model.inertias[j]``) carries the link of that
    joint plus every link rigidly attached to it. Each must pass
    :func:`check_inertia`; the message names the link.
    """
    names = body_names(model)
    for j in range(1, model.njoints):
        body = model.inertias[j]
        check_inertia(float(body.mass), np.array(body.inertia), what=names[j], source=source)


def as_vector(value: object, size: int, argument: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of shape ``(size,)``.

    Raises:
        ShapeError: wrong shape (the message names ``argument``).
        NonFiniteError: NaN or inf inside.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(argument, (size,), ()) from None
    if array.shape != (size,):
        raise ShapeError(argument, (size,), tuple(array.shape))
    if not np.isfinite(array).all():
        raise NonFiniteError(argument, int(np.flatnonzero(~np.isfinite(array))[0]))
    return array


def as_matrix_gain(value: object, size: int, argument: str) -> np.ndarray:
    """Return a gain given as a scalar, a ``(size,)`` diagonal or a ``(size, size)`` matrix.

    The result is a ``(size, size)`` symmetric positive-definite matrix.

    Raises:
        ShapeError, NonFiniteError, ConfigurationError: naming ``argument``.
    """
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.ndim == 1:
        array = np.diag(as_vector(array, size, argument))
    if array.shape != (size, size):
        raise ShapeError(argument, (size, size), tuple(array.shape))
    if not np.isfinite(array).all():
        raise NonFiniteError(argument, "matrix")
    if not np.allclose(array, array.T):
        raise ConfigurationError(f"gain {argument!r} must be symmetric")
    if np.linalg.eigvalsh(array)[0] <= 0.0:
        raise ConfigurationError(f"gain {argument!r} must be positive definite")
    return array
