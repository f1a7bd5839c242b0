"""Helpers shared by the dataclass configs: strict construction from plain dicts."""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

from teleop.errors import InvalidConfig

T = TypeVar("T")


def from_dict[T](cls: type[T], values: dict[str, Any]) -> T:
    """Build a config dataclass from a dict, raising on keys the dataclass does not have.

    Args:
        cls: A dataclass type.
        values: Field values by name.
    """
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - names)
    if unknown:
        raise InvalidConfig(f"Unknown key(s) {unknown} for {cls.__name__}. Valid keys: {', '.join(sorted(names))}")
    return cls(**values)


def require(condition: bool, message: str) -> None:
    """Raise :class:`InvalidConfig` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise InvalidConfig(message)
