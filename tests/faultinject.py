"""A fault-injecting file layer for tests: every Python-level file-system step of an episode save is
counted, and at the chosen step the process dies at once (as under ``kill -9``) or the step fails
with "no space left on device" (then only the steps that can take space are counted).

Counted steps: opening a file for writing, each write of a parquet table or of a video container,
closing them, every rename, replace, move, copy, unlink, mkdir and rmtree, through ``os``, ``shutil``,
``pathlib``, ``pyarrow`` and ``av``. Counting starts when a save begins (``Recorder.save_episode``).
"""

from __future__ import annotations

import builtins
import errno
import functools
import os
import pathlib
import shutil
import sys
from typing import Any

STATE = {"armed": False, "count": 0, "at": 0, "mode": "kill", "log": []}
FREEING = ("unlink", "remove", "rmdir", "rmtree", "rename", "replace")  # no space taken: a full disk fails none


def _step(name: str) -> None:
    if not STATE["armed"] or (STATE["mode"] != "kill" and name.split(".")[-1] in FREEING):
        return
    STATE["count"] += 1
    STATE["log"].append(name)
    if STATE["count"] == STATE["at"]:
        if STATE["mode"] == "kill":
            sys.stdout.flush()
            os._exit(137)
        raise OSError(errno.ENOSPC, "No space left on device (injected)")


def _wrap(owner: Any, attr: str, name: str, when: Any = None) -> None:
    original = getattr(owner, attr)

    @functools.wraps(original)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if when is None or when(*args, **kwargs):
            _step(name)
        return original(*args, **kwargs)

    setattr(owner, attr, wrapper)


def _writing(*args: Any, **kwargs: Any) -> bool:
    mode = kwargs.get("mode", args[1] if len(args) > 1 else "r")
    return isinstance(mode, str) and any(c in mode for c in "wax+")


def install(at: int = 0, mode: str = "kill") -> None:
    """Count file-system steps of saves; at step ``at`` (1-based; 0: never) die or fail with ENOSPC."""
    import av
    import pyarrow.parquet as pq

    STATE.update(at=at, mode=mode, count=0, log=[])
    _wrap(builtins, "open", "open", _writing)
    for attr in ("replace", "rename", "remove", "unlink", "rmdir"):
        _wrap(os, attr, f"os.{attr}")
    for attr in ("mkdir", "makedirs"):  # a folder that is there already is no step (mkdir fails with EEXIST first)
        _wrap(os, attr, f"os.{attr}", lambda path, *a, **k: not os.path.exists(path))
    for attr in ("move", "copyfile", "copy", "copy2", "copytree", "rmtree"):
        _wrap(shutil, attr, f"shutil.{attr}")
    for attr in ("write_text", "write_bytes", "unlink", "rename", "replace", "touch"):
        _wrap(pathlib.Path, attr, f"Path.{attr}")
    for attr in ("__init__", "write_table", "close"):
        _wrap(pq.ParquetWriter, attr, f"ParquetWriter.{attr}")
    _wrap(av, "open", "av.open", lambda *a, **k: "w" in str(k.get("mode", a[1] if len(a) > 1 else "r")))

    from vtdata.dataset.recorder import Recorder

    original = Recorder.save_episode

    def save_episode(self: Recorder, *args: Any, **kwargs: Any) -> Any:
        STATE["armed"] = True
        try:
            return original(self, *args, **kwargs)
        finally:
            STATE["armed"] = False

    Recorder.save_episode = save_episode  # type: ignore[method-assign]
