"""Domain errors. Each subclasses ValueError so callers can still catch ValueError."""

from __future__ import annotations


class QuadadaptError(ValueError):
    """Base of every input error quadadapt reports; its message is one line naming the field."""


class ParameterError(QuadadaptError):
    """A vehicle, rotor or controller parameter is out of range or physically impossible."""


class ScenarioError(QuadadaptError):
    """A scenario file is missing, malformed, or names an unknown or invalid field."""


class OutputError(QuadadaptError):
    """A run folder or other output cannot be written where asked (checked before flying)."""


class Interrupted(Exception):
    """Raised (by a signal handler) to stop a flight early; the flight keeps what it has.
    Not an input error: ``signal_name`` (SIGTERM, ...) and the command's ``exit_code``."""

    def __init__(self, signal_name: str, exit_code: int) -> None:
        super().__init__(signal_name)
        self.signal_name, self.exit_code = signal_name, exit_code
