"""The toolkit's exceptions: one root, specific subclasses that carry context.

Every error the toolkit raises on purpose derives from :class:`PredictiveControlError`.
Each one says what is wrong, where (file, element, joint, time) and how to fix it; the
command line maps each class to a one-line message and its own exit code
(:attr:`PredictiveControlError.exit_code`).
"""

from __future__ import annotations

from collections.abc import Iterable


class PredictiveControlError(Exception):
    """Root of all errors raised by predictive-control.

    Args:
        message: What is wrong and how to fix it.
        hint: An optional suggestion appended to the message.
    """

    exit_code = 2

    def __init__(self, message: str, hint: str | None = None):
        self.message = message
        self.hint = hint
        super().__init__(message if hint is None else f"{message} ({hint})")


class ModelError(PredictiveControlError, ValueError):
    """A robot description (URDF, passive joints, TCP frame) is invalid (a ``ValueError``).

    Attributes:
        reason: The message without the location prefix, for re-raising the error with
            another location (e.g. once the file name is known).
        file: The file the error is in, or None.
        element: The element (e.g. ``joint 'A3'``), or None.
    """

    exit_code = 3

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        element: str | None = None,
        hint: str | None = None,
    ):
        self.reason = message
        self.file = file
        self.element = element
        where = ": ".join(p for p in (file, element) if p)
        super().__init__(f"{where}: {message}" if where else message, hint)


class URDFError(ModelError):
    """A URDF file cannot be read or violates the passive-joint convention."""


class PassiveJointError(ModelError):
    """A passive-joint specification is invalid (unknown joint, bad numbers)."""

    def __init__(
        self,
        message: str,
        *,
        joint: str | None = None,
        file: str | None = None,
        hint: str | None = None,
    ):
        self.joint = joint
        super().__init__(
            message, file=file, element=f"joint '{joint}'" if joint else None, hint=hint
        )


class FrameNotFoundError(ModelError):
    """The requested TCP frame does not exist; lists the frames that do."""

    def __init__(self, frame: str, available: Iterable[str], *, file: str | None = None):
        self.frame = frame
        self.available = list(available)
        shown = ", ".join(self.available[:40])
        more = "" if len(self.available) <= 40 else f", ... ({len(self.available)} in all)"
        super().__init__(
            f"no frame named '{frame}'",
            file=file,
            hint=f"frames that exist: {shown}{more}; pass one of them as the TCP frame",
        )


class ActuationError(ModelError):
    """The actuation cannot be controlled (e.g. every joint is passive)."""


class UnsupportedModelError(ModelError):
    """The robot file describes something the toolkit cannot model (a floating base, a
    spring on a motor-driven MJCF joint, an MJCF ``<include>``); the message says what to
    do instead."""


class ModelWarning(UserWarning):
    """Content of a robot file that changes the dynamics but that the toolkit does not model
    (``<dynamics friction>``, transmission reductions, locked mimic joints, ...).

    :func:`~predictive_control.model.robot.load_robot` issues one such warning per robot,
    naming everything it leaves out; the same lines are in ``Robot.notes``.
    """


class TaskWarning(UserWarning):
    """A task that can run but not as asked: more outputs than motors, or outputs the
    motors cannot move at the start (named, with the reason)."""


class DeadlineWarning(RuntimeWarning):
    """A plan of the background planner was not finished when the next was due: the
    previous plan goes on (said once per run; ``OwnLoopController.timing`` counts them)."""


class SettingsNote(UserWarning):
    """A setting the toolkit changed before a run so that the run can work, with the
    reason (e.g. more segments for an arm with fast modes,
    :func:`~predictive_control.experiments.tracking.prepare_track`). The command line
    prints it as a note line."""


def _located(message: str, file: str | None, row: int | None, column: str | None) -> str:
    """``file, row 3, column 'x': message`` (the parts that are given)."""
    parts = [p for p in (file, f"row {row}" if row is not None else None) if p]
    if column is not None:
        parts.append(f"column '{column}'")
    where = ", ".join(parts)
    return f"{where}: {message}" if where else message


class _LocatedError(PredictiveControlError):
    """An error in one place of a data file: its message is prefixed with the file, the
    row and the column that are given (``file, row 3, column 'x': ...``)."""

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        row: int | None = None,
        column: str | None = None,
        hint: str | None = None,
    ):
        self.file, self.row, self.column = file, row, column
        super().__init__(_located(message, file, row, column), hint)


class PathError(_LocatedError, ValueError):
    """A reference path (CSV file or shape parameters) is invalid (a ``ValueError``)."""

    exit_code = 4


class InfeasiblePathError(PathError):
    """The robot cannot follow the path (it leaves the TCP's plane or the workspace, or it
    starts away from the TCP); raised before the run."""


class SettingsError(PredictiveControlError, ValueError):
    """A controller or simulation setting is out of range (a ``ValueError``)."""

    exit_code = 5

    def __init__(self, name: str, value: object, requirement: str):
        self.name = name
        self.value = value
        super().__init__(f"setting {name}={value!r} is invalid: {requirement}")


class SettingsTypeError(SettingsError, TypeError):
    """A setting is not of the kind its field takes (a string for a number, say); also a
    ``TypeError``."""


class FastModeError(SettingsError):
    """The segments of a section are too long for the arm's fastest mode, and the toolkit
    will not raise their number that far by itself; the message says where the mode comes
    from (the arm's own springs and dampers, or the cost weights) and what would help.

    Attributes:
        needed: The segments the first section needs.
    """

    def __init__(self, message: str, needed: int):
        self.needed = needed
        self.name, self.value = "segments", needed
        PredictiveControlError.__init__(self, message)


class StartError(SettingsError):
    """The run cannot work from its start, found before it: a joint outside its limits
    (joint, value, range), a motor whose limit is below the torque that holds the arm
    there (joint, need, limit), or a task the motors cannot move at all."""

    def __init__(self, name: str, message: str):
        self.name, self.value = name, None
        PredictiveControlError.__init__(self, message)


class BracketError(SettingsError):
    """The values given to ``find_boundary`` do not bracket a stability edge.

    Raised by :func:`predictive_control.sweeps.find_boundary`; ``name`` is "stable" or
    "unstable": the value that is wrong.
    """


class NumericalError(PredictiveControlError):
    """A linear-algebra step of the controller failed (singular matrix, resonance)."""

    exit_code = 6

    def __init__(self, message: str, *, time_s: float | None = None, hint: str | None = None):
        self.time_s = time_s
        self.reason = message
        where = f"at t = {time_s:.4f} s: " if time_s is not None else ""
        super().__init__(where + message, hint)


class SylvesterResonanceError(NumericalError):
    """Eq. (43) has no solution for this basis (mathematical resonance)."""


class SingularSystemError(NumericalError):
    """A_z,ho (Eq. (36)) or A_bc (Eq. (48)) is singular."""


class SimulationDiverged(PredictiveControlError):
    """The closed loop left the documented bounds; the partial result is kept.

    Attributes:
        time_s: Simulation time at which divergence was detected [s].
        reason: Which bound was violated.
        result: The partial :class:`~predictive_control.result.SimulationResult`.
    """

    exit_code = 7

    def __init__(self, reason: str, time_s: float, result: object = None, hint: str | None = None):
        self.reason = reason
        self.time_s = time_s
        self.result = result
        super().__init__(f"simulation diverged at t = {time_s:.3f} s: {reason}", hint)


class OutputError(PredictiveControlError):
    """Results cannot be written (output path is a file, no permission, disk full).

    Attributes:
        path: The output file or directory.
    """

    exit_code = 8

    def __init__(self, path: str, message: str, hint: str | None = None):
        self.path = path
        super().__init__(f"{path}: {message}", hint)


class OutputExistsError(OutputError):
    """An output directory already holds results and overwriting was not asked for."""

    def __init__(self, path: str):
        super().__init__(
            path,
            "output directory already holds results",
            "pass --overwrite to replace them or choose another --out",
        )


class RecordError(_LocatedError):
    """A motion record (a ``track`` result or a CSV log) cannot be identified from: a
    missing column, a time that does not increase or is not uniform, a value that is not
    finite, a record too short for the differentiator.

    Attributes:
        file: The record's file or directory, or None.
        row: The row of a CSV file (1 = the first data row), or None.
        column: The column, or None.
    """

    exit_code = 12


class UnexcitedParameterError(RecordError):
    """The record's motion does not excite a requested parameter (its regressor column is
    zero or a combination of the others), so it cannot be identified from it.

    Attributes:
        parameters: The names of the parameters that are not excited.
    """

    def __init__(self, parameters: Iterable[str], why: str, *, file: str | None = None):
        self.parameters = list(parameters)
        super().__init__(
            f"the motion does not excite {', '.join(self.parameters)} ({why})",
            file=file,
            hint="record a motion that moves these joints (predictive-control identify "
            "--excite runs one on the plant), or leave the parameters out",
        )


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is among the causes (or contexts) of ``exc``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
