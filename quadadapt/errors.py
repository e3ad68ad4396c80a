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
