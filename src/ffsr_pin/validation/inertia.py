"""The physics of one rigid body's inertia: a positive mass, a symmetric positive-definite rotational inertia
whose principal moments obey the triangle inequality."""

from __future__ import annotations

import numpy as np

from ..exceptions import InvalidRobotError

#: Relative tolerance on the triangle inequality of principal moments.
TRIANGLE_RTOL = 1e-9


def inertia_problem(mass: float, inertia: np.ndarray) -> str | None:
    """Why a rigid-body inertia is unphysical, or ``None`` when it is valid.

    Args:
        mass: body mass [kg]; must be finite and > 0.
        inertia: rotational inertia about the centre of mass, ``(3, 3)`` [kg m^2];
            must be symmetric positive definite with principal moments
            ``I1 <= I2 + I3`` (and permutations).

    Returns:
        A phrase to follow the body's name, e.g. ``"has mass 0.0 kg; ..."``.
    """
    if not np.isfinite(mass) or mass <= 0.0:
        return f"has mass {mass!r} kg; a moving body needs a finite positive mass"
    inertia = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        return "has a non-finite inertia"
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(inertia).max())):
        return "has a non-symmetric inertia"
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0.0:
        return f"has an inertia that is not positive definite (principal moments {moments.tolist()} kg m^2)"
    if moments[2] > moments[0] + moments[1] + TRIANGLE_RTOL * moments.sum():
        return (f"has principal moments {moments.tolist()} kg m^2 that violate the triangle "
                "inequality I3 <= I1 + I2 (no real mass distribution has them)")
    return None


def check_inertia(
    mass: float, inertia: np.ndarray, *, what: str, source: str | None = None
) -> None:
    """Refuse an unphysical rigid-body inertia (see :func:`inertia_problem`).

    Args:
        mass: body mass [kg].
        inertia: rotational inertia about the centre of mass ``(3, 3)`` [kg m^2].
        what: the name used in messages (link or body name).
        source: the file the body comes from, for messages.

    Raises:
        InvalidRobotError: naming ``what``.
    """
    problem = inertia_problem(mass, inertia)
    if problem is not None:
        raise InvalidRobotError(f"link {what!r} {problem}", source=source, item=what)
