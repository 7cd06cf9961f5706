"""The project's exceptions: one base class, each message says what to fix."""

from __future__ import annotations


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


class ControllerError(HqpError, RuntimeError):
    """The controller refuses to compute a torque (bad measurement, failed solve)."""
