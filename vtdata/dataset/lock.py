"""One writer per dataset (or run folder): an exclusive lock held as long as the writer runs.

The lock is a ``flock`` on a file beside the folder (``.<name>.lock``, so it can be taken before the
folder exists, as LeRobot wants to create it). The kernel drops it when its holder dies, however it
dies, so a lock left by a killed process is taken over at once; the file keeps the holder's PID for the
message a second writer gets.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from vtdata.errors import VtdataError


class FolderLocked(VtdataError):
    """Another process is writing the folder."""


def lock_path(folder: Path) -> Path:
    folder = Path(folder).resolve()
    return folder.with_name(f".{folder.name}.lock")


class FolderLock:
    """Exclusive write access to ``folder`` until :meth:`release` (or the process ends).

    Raises:
        FolderLocked: Another live process holds it; the message names its PID.
    """

    def __init__(self, folder: Path, what: str = "dataset") -> None:
        self.path = lock_path(folder)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd: int | None = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(self._fd)
            self._fd = None
            raise FolderLocked(
                f"{folder} is being written by process {holder} (another vtdata command holds {self.path}); "
                f"wait for it to finish or stop it, then run again"
            ) from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __del__(self) -> None:
        self.release()
