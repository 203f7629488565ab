"""The error tree of ffsr-pin.

Every error the library raises on purpose derives from :class:`FfsrPinError`,
so ``except ffsr_pin.FfsrPinError`` catches all refusals of bad input without
hiding genuine bugs. Subclasses carry the context a user needs to fix the
input (the offending link, joint, frame or argument).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class FfsrPinError(Exception):
    """Root of every error raised deliberately by ffsr-pin."""


class InvalidRobotError(FfsrPinError):
    """The robot description (file, URDF, inertias, structure) is not usable.

    Attributes:
        source: the file (or other origin) of the description, if known.
        item: the (first) link or joint that is at fault, if one is.
        items: every link or joint at fault (``[item]`` unless several are).
    """

    def __init__(self, message: str, *, source: str | None = None, item: str | None = None):
        prefix = f"{source}: " if source else ""
        super().__init__(prefix + message)
        self.source = source
        self.item = item
        self.items: list[str] = [item] if item is not None else []


class MissingMeshError(InvalidRobotError, ValueError):
    """A mesh of the robot's visuals cannot be found or read.

    Attributes:
        mesh: the mesh file as written in the URDF (e.g. ``package://pkg/m.stl``).
        package_dirs: the directories searched for ``package://`` paths.
    """

    def __init__(self, message: str, *, mesh: str, package_dirs: Sequence[str], source: str | None = None):
        super().__init__(message, source=source, item=mesh)
        self.mesh = mesh
        self.package_dirs = list(package_dirs)


class FfsrPinWarning(UserWarning):
    """A warning of the library that can also say its advice in a scenario file's terms.

    Attributes:
        file_message: the same message naming the scenario-file key instead of the Python API
            (e.g. ``[simulation] joint_friction = true`` for ``joint_friction=True``), or ``None``; the
            command line shows it (``ffsr-pin: note: ...``).
    """

    def __init__(self, message: str, *, file_message: str | None = None) -> None:
        super().__init__(message)
        self.file_message = file_message


class RobotDescriptionWarning(UserWarning):
    """The robot description is accepted, but part of it is suspicious or not used as written."""


class UnknownFrameError(FfsrPinError, KeyError):
    """A frame name that the model does not contain, or that names no frame of the robot (``why``: e.g. the
    world, ``universe``). The message lists the valid names."""

    def __init__(self, name: str, valid: Sequence[str], *, close: Sequence[str] = (), why: str = ""):
        self.name = name
        self.valid = list(valid)
        self.close = list(close)  # the valid names nearest to ``name`` (difflib), if asked for
        hint = f" (did you mean {', '.join(map(repr, self.close))}?)" if self.close else ""
        what = f"frame {name!r} {why}" if why else f"unknown frame {name!r}"
        super().__init__(f"{what}{hint}; valid frames: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class ShapeError(FfsrPinError, ValueError):
    """An array argument has the wrong shape.

    Attributes:
        argument: the argument's name.
        expected: the shape that was expected.
        got: the shape that was passed.
        hint: what the argument means, when the shape suggests a mix-up of conventions.
    """

    def __init__(self, argument: str, expected: tuple[int, ...], got: tuple[int, ...], *, hint: str = ""):
        self.argument = argument
        self.expected = expected
        self.got = got
        self.hint = hint
        super().__init__(f"argument {argument!r} has shape {got}, expected {expected}" + (f" ({hint})" if hint else ""))


class NonFiniteError(FfsrPinError, ValueError):
    """An array argument contains NaN or infinity."""

    def __init__(self, argument: str, index: Any):
        self.argument = argument
        self.index = index
        super().__init__(f"argument {argument!r} is not finite (NaN or inf at index {index})")


class ConfigurationError(FfsrPinError, ValueError):
    """An option, gain or parameter has an invalid value (named in the message)."""


class SimulationDiverged(FfsrPinError):
    """A simulation left the finite or configured-bounded state space.

    Attributes:
        time: the simulated time [s] at which divergence was detected.
        quantity: what diverged (e.g. ``"dq"`` or ``"tau"``).
        partial: the result recorded up to that time (a ``SimulationResult``).
    """

    def __init__(self, message: str, *, time: float, quantity: str, partial: Any = None):
        super().__init__(message)
        self.time = time
        self.quantity = quantity
        self.partial = partial


class ControllerError(SimulationDiverged):
    """A controller raised during a run: the run stops at that control sample, keeping what was simulated.

    A :class:`SimulationDiverged` (``quantity`` is ``"controller"``), so that whatever keeps the partial
    result of a run that stopped early (the command line's ``.partial.npz``, a campaign row) keeps this one
    too; the message names the controller, the time, the exception and where it was raised.

    Attributes:
        controller: the controller's name.
        time: the time [s] of the control sample whose call raised.
        error: the exception the controller raised (also ``__cause__``).
        partial: the result up to the last sample before that one (a ``SimulationResult``; from
            :func:`ffsr_pin.simulate_batch`, a list of them, one per run).
    """

    def __init__(self, message: str, *, controller: str, time: float, error: BaseException, partial: Any = None):
        super().__init__(message, time=time, quantity="controller", partial=partial)
        self.controller = controller
        self.error = error


class EventError(ConfigurationError):
    """An event of a run cannot do what it was set up to do when it fires (e.g. a capture of a target beyond
    the capture's reach): the run stops there.

    Attributes:
        time: the simulated time [s] of the event.
        event: its index in the run's events.
        partial: the result recorded up to that time (a ``SimulationResult``), set by ``simulate``.
    """

    def __init__(self, message: str, *, time: float, event: int, partial: Any = None):
        super().__init__(message)
        self.time = time
        self.event = event
        self.partial = partial


class ScheduleWarning(UserWarning):
    """Part of a run's schedule cannot happen: an event that never fired (with the closest its condition came),
    a wrench pulse partly outside the run."""


class SingularInertiaError(FfsrPinError, ValueError):
    """The joint-space inertia :math:`H` (or its base block :math:`H_b`) is not positive definite at a state.

    Raised at run time by the momentum reduction (:mod:`ffsr_pin.dynamics.reduction`):
    the state, not the robot file, is named. A robot whose base inertia is
    singular from the start is refused when it is built, with an
    :class:`InvalidRobotError`.
    """


class ResultFileError(FfsrPinError):
    """A file that should hold a simulation result is missing, unreadable or not a result."""


class FileAccessError(FfsrPinError, OSError):
    """A file or folder that cannot be read or written: the operating system's refusal, naming the path.

    An ``OSError`` too, so that code catching the operating system's errors still catches it.

    Attributes:
        path: the file or folder (the destination of a write, not its temporary file).
        reason: what the operating system said, in words (e.g. ``"is a folder, not a file"``).
    """

    #: Plain words for the refusals a user meets most (else the operating system's own text).
    REASONS: dict[type[OSError], str] = {
        FileExistsError: "exists and is not a folder",
        NotADirectoryError: "a part of the path is a file, not a folder",
        IsADirectoryError: "is a folder, not a file",
        PermissionError: "permission denied",
        FileNotFoundError: "no such file or folder",
    }

    def __init__(self, path: str, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = path
        self.reason = reason

    def __str__(self) -> str:  # OSError would format its own arguments
        return str(self.args[0])

    @classmethod
    def from_os_error(cls, error: OSError, path: Any = None) -> FileAccessError:
        """The error naming ``path`` (default: the destination ``filename2`` of a rename, else ``filename``)."""
        if isinstance(error, FileAccessError):
            return error
        if path is None:
            path = error.filename2 if error.filename2 is not None else error.filename
        reason = next((text for kind, text in cls.REASONS.items() if isinstance(error, kind)), None)
        reason = reason or (error.strerror or str(error) or type(error).__name__).lower()
        return cls("(no file name)" if path is None else str(path), reason)


class CampaignStoreError(FfsrPinError):
    """A directory that should hold a campaign store is not one (no ``campaign.json``), or one of its files
    (the manifest, a part file) is damaged (named)."""


class UsageError(FfsrPinError):
    """Command-line arguments that contradict or miss each other (``ffsr-pin``)."""


class FeatureUnavailable(FfsrPinError):
    """An optional part (plots, meshcat playback, campaign) is not available in this installation."""


class IncompatibleDependency(FeatureUnavailable):
    """Two installed packages that an optional part needs do not work together (e.g. ``pin`` and ``crocoddyl``
    built against different Pinocchio libraries: a cost on a frame would end the process).

    Attributes:
        versions: ``package -> installed version`` of the packages involved.
    """

    def __init__(self, message: str, *, versions: dict[str, str]):
        super().__init__(message)
        self.versions = dict(versions)


class VisualizationError(FfsrPinError, ValueError):
    """A result or option cannot be shown (missing array, bad frame rate, no robot...)."""


class KernelUnavailableError(FfsrPinError):
    """``FFSR_PIN_KERNEL=require`` and the compiled kernel cannot be built or used."""


class KernelUnavailableWarning(UserWarning):
    """The compiled kernel is not used; the (slower) pure-Python path runs instead."""


class KernelError(FfsrPinError, ValueError):
    """Input the compiled kernel refuses (a joint type it does not know, a singular inertia).

    The compiled module raises its own ``_ffsr_kernel.KernelError`` (a
    ``ValueError``); this is its place in the error tree, for the Python side
    of :mod:`ffsr_pin.dynamics.kernel` to raise.
    """
