"""Stopping training cleanly: SIGINT/SIGTERM recorded while a step runs, then a checkpoint and
:class:`TrainingInterrupted`."""

from __future__ import annotations

import signal
from pathlib import Path

from vtwm.errors import VtwmError


class TrainingInterrupted(VtwmError):
    """Training stopped on a signal after writing a checkpoint; ``--resume`` continues it exactly."""

    def __init__(self, step: int, checkpoint: Path, signum: int) -> None:
        super().__init__(f"interrupted at step {step} ({signal.Signals(signum).name}); checkpoint {checkpoint}")
        self.step, self.checkpoint, self.signum = step, checkpoint, signum


class StopSignals:
    """Records SIGINT/SIGTERM instead of acting on them while training (main thread only)."""

    def __init__(self) -> None:
        self.received: list[int] = []
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopSignals:
        try:
            for s in (signal.SIGINT, signal.SIGTERM):
                self._previous[s] = signal.signal(s, lambda signum, _frame: self.received.append(signum))
        except ValueError:  # not the main thread
            pass
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)  # type: ignore[arg-type]
