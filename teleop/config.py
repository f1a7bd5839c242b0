"""Helpers shared by the dataclass configs: strict construction from plain dicts (JSON), and back."""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from teleop.errors import InvalidConfig

T = TypeVar("T")


def from_dict[T](cls: type[T], values: dict[str, Any]) -> T:
    """Build a config dataclass from a dict (as :func:`to_dict` or JSON gives it), raising on keys the
    dataclass does not have.

    Nested dataclass fields are built from nested dicts, lists become tuples where the field is a
    tuple, strings become paths where it is a :class:`~pathlib.Path`. A class with a static
    ``upgrade(values) -> values`` gets to translate what an older version of it wrote first.

    Args:
        cls: A dataclass type.
        values: Field values by name.
    """
    if not isinstance(values, dict):
        raise InvalidConfig(f"{cls.__name__} needs a mapping of field values, got {type(values).__name__}")
    upgrade = getattr(cls, "upgrade", None)
    if callable(upgrade):  # a config that renamed or added fields reads what older versions wrote
        values = upgrade(values)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise InvalidConfig(f"Unknown key(s) {unknown} for {cls.__name__}. Valid keys: {', '.join(sorted(fields))}")
    hints = typing.get_type_hints(cls)
    return cls(**{k: _coerce(hints[k], v) for k, v in values.items()})


def to_dict(config: Any) -> dict[str, Any]:
    """A config dataclass as JSON-ready values (tuples as lists, paths as strings)."""
    return {k: _plain(v) for k, v in dataclasses.asdict(config).items()}


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def _coerce(hint: Any, value: Any) -> Any:
    if value is None:
        return None
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        return _coerce(options[0], value) if len(options) == 1 else value
    if dataclasses.is_dataclass(hint) and isinstance(value, dict):
        return from_dict(hint, value)  # type: ignore[arg-type]
    if (hint is tuple or origin is tuple) and isinstance(value, list | tuple):
        return tuple(value)
    if hint is Path and isinstance(value, str):
        return Path(value)
    return value


def require(condition: bool, message: str) -> None:
    """Raise :class:`InvalidConfig` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise InvalidConfig(message)
