"""Finished planning trials kept on disk as they finish, so a killed evaluation resumes where it stopped.

One JSON line per finished trial, after a header line naming what the trials were run with (the
checkpoint and the evaluation settings that change a trial's outcome). Reopened with the same header,
the finished trials are kept and only the others run; with a different one it refuses, naming what
differs, rather than mixing trials of two evaluations in one report. A setting added after a log was
begun is missing from its header: it counts as that setting's default (what the trials ran with).
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path
from typing import Any

from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)

# settings that only change how fast the trials run, not their rows
_NOT_IDENTITY = ("workers", "threads", "trials")


def identity(checkpoint: str, config: dict[str, Any]) -> dict[str, Any]:
    """What a trial's row depends on: the planner and every evaluation setting but the speed ones."""
    kept = {k: v for k, v in config.items() if k not in _NOT_IDENTITY}
    return json.loads(json.dumps({"checkpoint": checkpoint, **kept}, default=str))


def defaults(config: Any) -> dict[str, Any]:
    """The default of every field of the dataclass ``config`` that has one, nested dataclasses as their
    dicts (JSON as in :func:`identity`): what a header written before a field existed stands for."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        if f.default is not dataclasses.MISSING:
            value = f.default
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        else:
            continue
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            value = dataclasses.asdict(value)
        out[f.name] = value
    return json.loads(json.dumps(out, default=str))


def _filled(header: dict[str, Any], ident: dict[str, Any], default: dict[str, Any]) -> dict[str, Any]:
    """``header`` with each key of ``ident`` it lacks (at any depth) taken from ``default``."""
    out = dict(header)
    for key, value in ident.items():
        if key not in out and key in default:
            out[key] = default[key]
        elif isinstance(value, dict) and isinstance(out.get(key), dict) and isinstance(default.get(key), dict):
            out[key] = _filled(out[key], value, default[key])
    return out


class TrialLog:
    """The finished trials of one (checkpoint, settings) evaluation in ``path`` (JSON lines).

    Args:
        path: The log file, (re)written with its header as the first trial finishes when it is missing
            or ``resume`` is False (an evaluation that fails before any trial leaves none); None keeps
            the trials in memory only.
        ident: :func:`identity` of the evaluation.
        resume: Keep the trials already in ``path`` (False: start it again).
        default: :func:`defaults` of the settings: what a setting missing from an older header was.
    """

    def __init__(
        self, path: Path | None, ident: dict[str, Any], resume: bool = True, default: dict[str, Any] | None = None
    ) -> None:
        self.path, self.ident, self.default = (Path(path) if path is not None else None), ident, default or {}
        self.rows: dict[int, dict] = {}
        self.about: dict | None = None
        self._fresh = not (resume and self.path is not None and self.path.is_file())
        if not self._fresh:
            self._read()

    def _read(self) -> None:
        assert self.path is not None
        text = self.path.read_text()
        if not text.endswith("\n"):  # the line a kill cut short: dropped, that trial runs again
            logger.warning("%s: dropping an unfinished last line", self.path)
            text = text[: text.rfind("\n") + 1]
            self.path.write_text(text)
        if not text:  # killed as its header was written
            self._fresh = True
            return
        header, self.rows, self.about = parse(text)
        header = _filled(header, self.ident, self.default)
        if header != self.ident:
            differ = sorted(k for k in {*header, *self.ident} if header.get(k) != self.ident.get(k))
            raise VtdataError(
                f"{self.path} holds trials of another evaluation (differs in: {', '.join(differ) or 'its header'}); "
                "run with the same settings to resume it, or delete it to start again"
            )
        if self.rows:
            logger.info("%s: %d finished trial(s) kept", self.path, len(self.rows))

    def add(self, trial: int, row: dict, about: dict) -> None:
        """Keep one finished trial (appended and flushed at once), as JSON gives it back (plain bools
        and floats), so a trial read back from the log is the same as one just run."""
        line = json.dumps({"trial": trial, "row": row, "about": about}, default=plain)
        entry = json.loads(line)
        self.rows[trial], self.about = entry["row"], entry["about"]
        if self.path is not None:
            if self._fresh:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self.path.write_text(json.dumps({"header": self.ident}) + "\n")
                self._fresh = False
            with self.path.open("a") as f:
                f.write(line + "\n")
                f.flush()


def parse(text: str) -> tuple[dict[str, Any], dict[int, dict], dict | None]:
    """A log's header, its finished trials by index, and what the last says about the planner (an
    unfinished last line, one a kill cut short, left out)."""
    lines = text[: text.rfind("\n") + 1].splitlines()
    header = json.loads(lines[0]).get("header") if lines else {}
    rows, about = {}, None
    for line in lines[1:]:
        entry = json.loads(line)
        rows[int(entry["trial"])], about = entry["row"], entry["about"]
    return header, rows, about


def read(path: Path) -> tuple[dict[str, Any], dict[int, dict], dict | None]:
    """:func:`parse` of the log at ``path``, without changing it (for a report while it still runs)."""
    return parse(Path(path).read_text())


def plain(value: Any) -> Any:
    """What ``json.dumps`` cannot write, as it can (``default=``): a dataclass as its dict, an array or
    tensor as its list, anything else as its string."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)
