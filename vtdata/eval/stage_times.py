"""Wall time per stage of a resumable run, kept in one JSON file (a study's ``stages.json``).

A stage's time is saved while it runs (:class:`StageClock`), so a run killed mid-stage (a session's
end) keeps the time it ran and a stage resumed later adds to it. Each run of a stage saves the span
it ran, ``[start, end]`` in Unix time [s]; the stage's time is the length of the union of its spans,
so two processes running one stage at once (the held-out stage's planners split over two commands)
count their common wall time once. Several processes may write one file at once (studies of other
planning options in the same folder): each writes under a file lock, through a temporary file of
its own. A file from before spans (a stage's value a plain number of seconds) reads as that number,
and spans saved later add to it.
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
    """Stage name -> seconds, in the JSON file ``path``: ``{stage: {"before": s, "spans": [[start, end,
    pid], ...]}}``.

    Args:
        path: The file (``stages.json``); its lock is ``<path>.lock`` beside it.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.lock = self.path.with_suffix(self.path.suffix + ".lock")

    def _load(self) -> dict[str, dict]:
        raw = json.loads(self.path.read_text()) if self.path.is_file() else {}
        return {k: v if isinstance(v, dict) else {"before": float(v), "spans": []} for k, v in raw.items()}

    def read(self) -> dict[str, float]:
        """Every stage's time [s]: its spans' union, plus any time saved before spans ({} before the
        first)."""
        return {k: v.get("before", 0.0) + union_length(v["spans"]) for k, v in self._load().items()}

    def span(self, stage: str, start: float, end: float) -> None:
        """Save that this process ran ``stage`` from ``start`` to ``end`` (Unix time [s]); a span of
        this process with the same start is extended, not added again."""
        with locked(self.lock):
            times = self._load()
            entry = times.setdefault(stage, {"before": 0.0, "spans": []})
            mine = [s for s in entry["spans"] if s[0] == start and s[2] == os.getpid()]
            if mine:
                mine[0][1] = end
            else:
                entry["spans"].append([start, end, os.getpid()])
            tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
            tmp.write_text(json.dumps(times, indent=2))
            tmp.replace(self.path)  # a kill mid-write leaves the last state


def union_length(spans: list[list[float]]) -> float:
    """Length [s] of the union of the intervals ``[start, end, ...]``."""
    total, reach = 0.0, -float("inf")
    for start, end, *_ in sorted(spans):
        if end > reach:
            total += end - max(start, reach)
            reach = end
    return total


class StageClock:
    """Saves the span a stage has run to ``times`` every ``every`` seconds while it runs; at the end the
    whole span, when the stage did any work (set :attr:`did`) or has already saved some (a skipped stage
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
        self.start = time.time()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._tick, name=f"stage-clock-{stage}", daemon=True)

    def __enter__(self) -> StageClock:
        self.start = time.time()
        self.thread.start()
        return self

    def _flush(self) -> None:  # from the ticking thread, then once more after it has stopped
        self.times.span(self.stage, self.start, time.time())
        self.flushed = True

    def _tick(self) -> None:
        while not self.stop.wait(self.every):
            self._flush()

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join()
        if self.did or self.flushed or exc[0] is not None:
            self._flush()
