"""Command-line flags derived from the config dataclasses, so no default or help text is typed twice.

A flag takes its name (``--max-seconds`` for ``max_seconds``), type, default and help from the
dataclass field and its line in the class's ``Attributes:`` docstring; ``field(metadata=...)`` adds
``choices`` (named in the help; the dataclass itself refuses other values). Numbers are checked as they are parsed (a float must be finite), so bad input is one
line from argparse before anything runs; ranges are checked by the dataclass's ``__post_init__``.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import math
import re
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def attribute_docs(cls: type) -> dict[str, str]:
    """Field name -> its description in the Google-style ``Attributes:`` section of ``cls``'s docstring."""
    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    if "Attributes:" not in doc:
        return out
    name = None
    for line in doc.split("Attributes:", 1)[1].splitlines():
        if not line.strip():
            continue
        if re.match(r"^\S", line):  # the next section
            break
        m = re.match(r"^ {4}(\w+)(?: \([^)]*\))?: (.*)$", line)
        if m:
            name = m.group(1)
            out[name] = m.group(2).strip()
        elif name is not None:
            out[name] += " " + line.strip()
    return out


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def integer(text: str) -> int:
    """argparse type: an integer."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _scalar(hint: Any) -> tuple[Any, bool]:
    """(the scalar type, whether it is a list) of a field annotation."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        return _scalar(options[0]) if len(options) == 1 else (str, False)
    if origin in (list, tuple, Sequence) and typing.get_args(hint):
        return typing.get_args(hint)[0], True
    return hint, False


def _describe(default: Any) -> str:
    if isinstance(default, list | tuple):
        return " ".join(map(str, default)) or "none"
    return str(default)


def add_fields(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type,
    names: Sequence[str] | None = None,
    *,
    skip: Sequence[str] = (),
    required: Sequence[str] = (),
    positional: Sequence[str] = (),
    metavar: dict[str, str] | None = None,
) -> None:
    """Add one flag per field of the dataclass ``cls`` (``names`` only, minus ``skip``).

    Args:
        required: Fields whose flag must be given (their default is not used).
        positional: Fields given as positional arguments instead of flags.
    """
    docs = attribute_docs(cls)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in names if names is not None else list(fields):
        if name in skip:
            continue
        f = fields[name]
        scalar, many = _scalar(hints[name])
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None
        )  # fmt: skip
        text = docs.get(name, "")
        kwargs: dict[str, Any] = {}
        if "choices" in f.metadata:  # named in the help; the dataclass refuses others, naming them too
            text += f" One of: {', '.join(map(str, f.metadata['choices']))}."
        if scalar is bool and not many:
            action = argparse.BooleanOptionalAction if default else "store_true"
            parser.add_argument(flag(name), dest=name, action=action, default=bool(default), help=text)
            continue
        kwargs["type"] = f.metadata.get("parse") or {int: integer, float: finite_float, Path: Path}.get(scalar, str)
        if many:
            kwargs["nargs"] = "+"
        if metavar and name in metavar:
            kwargs["metavar"] = metavar[name]
        if name in positional:
            parser.add_argument(name, help=text, **kwargs)
            continue
        if name in required:
            parser.add_argument(flag(name), dest=name, required=True, help=text, **kwargs)
        else:
            shown = f" (default: {_describe(default)})" if default not in (None, "", ()) else ""
            parser.add_argument(flag(name), dest=name, default=default, help=text + shown, **kwargs)


def from_args[T](cls: type[T], args: argparse.Namespace, **values: Any) -> T:
    """An instance of ``cls`` from the parsed flags of its fields (those present), plus ``values``."""
    kwargs = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)}  # type: ignore[arg-type]
    kwargs.update(values)
    for name, value in list(kwargs.items()):
        if isinstance(value, list):
            hint = typing.get_type_hints(cls)[name]
            if typing.get_origin(hint) is tuple or hint is tuple:
                kwargs[name] = tuple(value)
    return cls(**kwargs)


def changed_flags(config: Any, skip: Sequence[str] = ()) -> list[str]:
    """The flags that reproduce ``config`` from its class's defaults (fields equal to their default left out)."""
    out: list[str] = []
    for f in dataclasses.fields(config):
        if f.name in skip:
            continue
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING
        )  # fmt: skip
        value = getattr(config, f.name)
        if value == default:
            continue
        if isinstance(value, bool):
            out.append(flag(f.name) if value else "--no-" + f.name.replace("_", "-"))
        elif isinstance(value, list | tuple):
            out += [flag(f.name), *map(str, value)]
        else:
            out += [flag(f.name), str(value)]
    return out
