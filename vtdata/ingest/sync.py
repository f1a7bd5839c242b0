"""Synchronization of multi-rate streams onto one frame clock, by timestamp.

Every stream keeps its own rate and true timestamps (a camera at 30 fps, tactile images at 30-60 Hz,
proprioception at hundreds of Hz). A dataset frame at time ``t`` takes, from each stream, the latest
sample stamped at or before ``t``; if that sample is older than the stream's tolerance the frame is
marked as missing that stream; stale data are never repeated silently. Messages that arrive
slightly out of order are sorted by stamp; a stamp that jumps back by more than ``max_reorder`` is
a broken clock and an error naming the stream and the time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vtdata.errors import VtdataError


class SyncError(VtdataError):
    """A stream that cannot be synchronized; the message names the stream and the time."""


@dataclass
class Stream:
    """One stream's samples.

    Attributes:
        name: Topic or feature name.
        times: Sample stamps in arrival order [s].
        tolerance: Oldest a sample may be at a frame time [s]; None: 1.5 median sample periods.
    """

    name: str
    times: np.ndarray
    tolerance: float | None = None

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64)
        if self.times.ndim != 1:
            raise SyncError(f"stream {self.name}: times must be 1-D, got shape {self.times.shape}")
        if not np.all(np.isfinite(self.times)):
            bad = int(np.flatnonzero(~np.isfinite(self.times))[0])
            raise SyncError(f"stream {self.name}: non-finite timestamp at message {bad}")

    def period(self) -> float:
        """Median spacing of the sorted stamps [s]."""
        if len(self.times) < 2:
            raise SyncError(f"stream {self.name}: {len(self.times)} sample(s), too few to know its rate")
        return float(np.median(np.diff(np.sort(self.times))))


@dataclass
class Alignment:
    """Which sample of each stream every frame takes.

    Attributes:
        frame_times: ``(F,)`` [s].
        index: Per stream ``(F,)`` index into the stream's *arrival-order* samples, -1 where missing.
        age: Per stream ``(F,)`` frame time minus the chosen sample's stamp [s] (NaN where missing).
        tolerance: Per stream, the tolerance used [s].
    """

    frame_times: np.ndarray
    index: dict[str, np.ndarray] = field(default_factory=dict)
    age: dict[str, np.ndarray] = field(default_factory=dict)
    tolerance: dict[str, float] = field(default_factory=dict)

    def valid(self) -> np.ndarray:
        """``(F,)``: frames that have every stream."""
        ok = np.ones(len(self.frame_times), dtype=bool)
        for idx in self.index.values():
            ok &= idx >= 0
        return ok

    def gaps(self) -> dict[str, list[float]]:
        """Per stream, the frame times it misses [s]."""
        return {n: self.frame_times[idx < 0].tolist() for n, idx in self.index.items() if (idx < 0).any()}


def frame_clock(start: float, end: float, fps: float) -> np.ndarray:
    """Frame times ``start, start + 1/fps, ...`` up to ``end`` (the last within half a period of it) [s]."""
    if fps <= 0:
        raise SyncError(f"fps must be > 0, got {fps}")
    n = int(np.floor((end - start) * fps + 0.5)) + 1
    return start + np.arange(max(n, 0)) / fps


def sort_stamps(stream: Stream, max_reorder: float) -> np.ndarray:
    """Arrival indices in stamp order; raises on a stamp more than ``max_reorder`` before an earlier one."""
    t = stream.times
    if len(t):
        running = np.maximum.accumulate(t)
        back = running - t
        if (back > max_reorder).any():
            k = int(np.flatnonzero(back > max_reorder)[0])
            raise SyncError(
                f"stream {stream.name}: timestamp {t[k]:.6f} s at message {k} is {back[k]:.3f} s before an "
                f"earlier one ({running[k]:.6f} s); non-monotonic beyond the {max_reorder} s reorder window"
            )
    return np.argsort(t, kind="stable")


def align(frame_times: np.ndarray, streams: list[Stream], max_reorder: float = 0.25, lead: float = 0.0) -> Alignment:
    """For every frame and stream, the latest sample at or before the frame time, within tolerance.

    Args:
        frame_times: ``(F,)`` frame clock [s].
        streams: The streams (arrival order; they are sorted by stamp here).
        max_reorder: Largest backwards step of a stamp that is taken as late arrival [s].
        lead: Samples stamped up to this much after a frame time still count as at it (clocks that
            tick on a grid, e.g. a simulator's physics step, around the ideal frame times) [s].
    """
    frame_times = np.asarray(frame_times, dtype=np.float64)
    out = Alignment(frame_times)
    for stream in streams:
        order = sort_stamps(stream, max_reorder)
        stamps = stream.times[order]
        tol = stream.tolerance if stream.tolerance is not None else 1.5 * stream.period()
        pos = np.searchsorted(stamps, frame_times + lead + 1e-9, side="right") - 1  # latest stamp <= t + lead
        age = np.where(pos >= 0, np.maximum(frame_times - stamps[np.maximum(pos, 0)], 0.0), np.nan)
        ok = (pos >= 0) & (age <= tol)
        out.index[stream.name] = np.where(ok, order[np.maximum(pos, 0)], -1)
        out.age[stream.name] = np.where(ok, age, np.nan)
        out.tolerance[stream.name] = tol
    return out


def windows(stream: Stream, frame_times: np.ndarray, k: int, tolerance: float, max_reorder: float = 0.25) -> np.ndarray:
    """``(F, k)`` arrival indices of the last ``k`` samples at or before each frame time, oldest first;
    -1 where fewer exist or a sample is older than ``tolerance`` times its place in the window
    (the newest within one tolerance, the next within two, ...)."""
    if k < 1:
        raise SyncError(f"the tactile window must be >= 1 frame, got {k}")
    order = sort_stamps(stream, max_reorder)
    stamps = stream.times[order]
    pos = np.searchsorted(stamps, np.asarray(frame_times, dtype=np.float64) + 1e-9, side="right") - 1
    out = np.full((len(frame_times), k), -1, dtype=np.int64)
    for j in range(k):  # j = 0 is the newest
        p = pos - j
        ok = p >= 0
        age = np.where(ok, frame_times - stamps[np.maximum(p, 0)], np.inf)
        ok &= age <= tolerance * (j + 1)
        out[:, k - 1 - j] = np.where(ok, order[np.maximum(p, 0)], -1)
    return out
