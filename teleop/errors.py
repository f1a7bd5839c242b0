"""Exceptions raised by teleop. All derive from :class:`TeleopError`."""

from __future__ import annotations

from collections.abc import Iterable


class TeleopError(Exception):
    """Base class of every error raised by the simulation and control code."""


class InvalidName(TeleopError):
    """A name (task, mode, finger, frame) that does not exist; the message lists the valid ones."""

    def __init__(self, kind: str, name: str, available: Iterable[str]) -> None:
        names = ", ".join(sorted(available))
        super().__init__(f"Unknown {kind} '{name}'. Available {kind}s: {names}")
        self.kind = kind
        self.name = name


class InvalidAction(TeleopError):
    """An action that does not have the expected shape or holds non-finite values."""


class InvalidConfig(TeleopError):
    """A configuration value outside its valid range, or an unknown configuration key."""


class ModelNotFound(TeleopError):
    """The robot models could not be loaded through mujoco_menagerie or from a given path."""
