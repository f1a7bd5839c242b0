"""Wall time per stage of a resumable run, kept in one JSON file (a study's ``stages.json``).

A stage's time is added while it runs (:class:`StageClock`), so a run killed mid-stage (a session's
end) keeps the time it ran and a stage resumed later adds to it. Several processes may add to one
file at once (studies of other planning options in the same folder): each adds under a file lock,
through a temporary file of its own.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def locked(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (created if missing) across processes; where the platform
    has no ``fcntl`` (Windows), no lock."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


class StageTimes:
    """Stage name -> seconds, in the JSON file ``path``.

    Args:
        path: The file (``stages.json``); its lock is ``<path>.lock`` beside it.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.lock = self.path.with_suffix(self.path.suffix + ".lock")

    def read(self) -> dict[str, float]:
        """Every stage's saved time [s] ({} before the first)."""
        return json.loads(self.path.read_text()) if self.path.is_file() else {}

    def add(self, stage: str, seconds: float) -> None:
        """Add ``seconds`` [s] to ``stage``'s saved time."""
        with locked(self.lock):
            times = self.read()
            times[stage] = times.get(stage, 0.0) + seconds
            tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
            tmp.write_text(json.dumps(times, indent=2))
            tmp.replace(self.path)  # a kill mid-write leaves the last total


class StageClock:
    """Adds a stage's wall time to ``times`` every ``every`` seconds while it runs; at the end the rest is
    added, when the stage did any work (set :attr:`did`) or has already counted some (a skipped stage
    counts nothing).

    Args:
        times: Where the time goes.
        stage: The stage's name there.
        every: How often a running stage adds its time [s].
    """

    def __init__(self, times: StageTimes, stage: str, every: float) -> None:
        if every <= 0:
            raise ValueError(f"every must be > 0 [s], got {every}")
        self.times, self.stage, self.every = times, stage, every
        self.did, self.flushed = False, False
        self.last = time.perf_counter()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._tick, name=f"stage-clock-{stage}", daemon=True)

    def __enter__(self) -> StageClock:
        self.thread.start()
        return self

    def _flush(self) -> None:  # from the ticking thread, then once more after it has stopped
        now = time.perf_counter()
        self.times.add(self.stage, now - self.last)
        self.last, self.flushed = now, True

    def _tick(self) -> None:
        while not self.stop.wait(self.every):
            self._flush()

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join()
        if self.did or self.flushed or exc[0] is not None:
            self._flush()
