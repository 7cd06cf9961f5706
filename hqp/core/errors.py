"""The project's exceptions: one base class, each message says what and where.

    HqpError
    ├── ConfigError (ValueError)       a scenario that does not describe a valid scenario
    ├── TaskError (ValueError)         a task built or computed from bad inputs
    ├── SolverError (ValueError)       a solver built with bad arguments (sizes, limits, options)
    ├── OutputError (ValueError)       an output folder a command cannot write into
    ├── WriteError (OSError)           an output file that could not be written (a full disk)
    ├── ControllerError (RuntimeError) the controller refuses to compute a torque this tick
    │   └── StateError                 a measurement it cannot use (wrong shape, not finite)
    │       └── MeasurementError       a measurement out of the joints' ranges
    ├── RenderError                    a video, a still or the live view that cannot be made
    ├── PlantFault                     the plant cannot go on (a real arm's reflex, its link)
    └── ArmError                       a real arm the command cannot or will not drive

``SweepError`` and ``BenchError`` (``hqp.apps.sweep``, ``hqp.apps.bench``) derive from ``HqpError``
too. The robot loader's ``robots.RobotError`` stays outside (``robots`` imports nothing of ``hqp``);
loading a scenario turns it into a ``ConfigError``.
"""

from __future__ import annotations

from pathlib import Path


class HqpError(Exception):
    """Base of every error hqp raises on purpose."""


class ConfigError(HqpError, ValueError):
    """A scenario file that does not describe a valid scenario.

    Attributes:
        source: the file (or "<string>") the scenario came from.
        problems: (key path, message) pairs, e.g. ("controller.stack[0].stiffness", "...").
    """

    def __init__(self, source: str, problems: list[tuple[str, str]]) -> None:
        self.source = source
        self.problems = problems
        lines = [
            f"{source}: {path}: {message}" if path else f"{source}: {message}"
            for path, message in problems
        ]
        super().__init__("\n".join(lines))


class TaskError(HqpError, ValueError):
    """A task that cannot be built from its configuration, or cannot compute its term."""


class SolverError(HqpError, ValueError):
    """A solver, or its torque limits, built with arguments it cannot work with."""


class OutputError(HqpError, ValueError):
    """An output folder (``--out``) that cannot be created or written into."""


class WriteError(HqpError, OSError):
    """An output file that could not be written (``hqp.core.files``): a full disk, a folder
    that refuses it. Nothing of it is left (its temporary file is removed); the commands exit 1
    (the run itself happened: this is not bad input).

    Attributes:
        path: the file that was being written.
        reason: what went wrong (the system's words, e.g. "No space left on device").
    """

    def __init__(self, path: str | Path, error: OSError) -> None:
        self.path = Path(path)
        self.reason = error.strerror or str(error)
        super().__init__(error.errno, self.reason)

    def __str__(self) -> str:
        folder = self.path.parent.as_posix() or "."
        return f"cannot write {self.path.name} in {folder}/: {self.reason}"


class RenderError(HqpError):
    """A video, a still or the live view that cannot be made (``hqp.viz.render``: what is
    missing, and why). Raised from a run's frame sink, it ends the run: it is not the
    controller's refusal of a tick."""


class ControllerError(HqpError, RuntimeError):
    """The controller refuses to compute a torque (bad measurement, failed solve)."""


class StateError(ControllerError):
    """A measurement the controller refuses to act on (non-finite or wrong shape)."""


class MeasurementError(StateError):
    """A measured q [rad] or q̇ [rad/s] the controller refuses: not finite, or out of range.

    Attributes:
        quantity: "q" or "qdot".
        joint: the joint's name (e.g. "A4").
        value: the measured value [rad or rad/s].
    """

    def __init__(self, message: str, quantity: str, joint: str, value: float) -> None:
        super().__init__(message)
        self.quantity, self.joint, self.value = quantity, joint, value


class PlantFault(HqpError):
    """The plant cannot go on mid-run (a real arm's reflex or lost link, a state it sent that
    is not finite): the run loop ends with this message as its stop reason."""


class ArmError(HqpError):
    """A real arm that cannot be driven or is refused before any motion: unreachable, another
    protocol, another robot than the scenario's, too far from the start posture, a model that
    does not match the controller's."""
