"""Episode saves as transactions: a kill at any moment leaves the dataset as it was before the episode,
or with it, never in between.

Each of vtdata's episode saves is its own LeRobot write session, and LeRobot starts new data, video and
episode-metadata files for a new session: the files of earlier episodes are never touched. What a save
does change in place is LeRobot's bookkeeping (``meta/info.json``, ``meta/stats.json``,
``meta/tasks.parquet``), and it counts the episode in ``info.json`` before the episode's metadata file is
complete. So before a save, :func:`begin` writes a journal (those three files, and the list of every
data, video and metadata file there is); :func:`commit` removes it once the save is complete; while a
journal exists the save did not finish, and :func:`rollback` restores the three files and deletes every
file the save added. ``vtdata repair`` and ``--resume`` roll back what they find.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

logger = logging.getLogger(__name__)

JOURNAL = ".vtdata-journal"
PENDING = ".vtdata-journal.tmp"
BOOKKEEPING = ("meta/info.json", "meta/stats.json", "meta/tasks.parquet")
CONTENT = ("data", "videos", "meta/episodes")  # folders whose files a save only adds to


def _files(root: Path) -> list[str]:
    out = []
    for folder in CONTENT:
        base = root / folder
        if base.is_dir():
            out += [p.relative_to(root).as_posix() for p in base.rglob("*") if p.is_file()]
    return sorted(out)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def begin(root: Path) -> None:
    """Write the journal of an existing dataset before a save changes it (atomically: it exists whole
    or not at all)."""
    root = Path(root)
    pending, journal = root / PENDING, root / JOURNAL
    if journal.exists():
        raise RuntimeError(f"{journal} exists: an earlier save was interrupted; roll it back first (vtdata repair)")
    shutil.rmtree(pending, ignore_errors=True)
    pending.mkdir()
    saved = []
    for name in BOOKKEEPING:
        src = root / name
        if src.is_file():
            dst = pending / name.replace("/", "__")
            shutil.copyfile(src, dst)
            with open(dst, "rb") as f:
                os.fsync(f.fileno())
            saved.append(name)
    manifest = {"bookkeeping": saved, "files": _files(root)}
    with open(pending / "manifest.json", "w") as f:
        json.dump(manifest, f)
        f.flush()
        os.fsync(f.fileno())
    _fsync_dir(pending)
    os.replace(pending, journal)
    _fsync_dir(root)


def commit(root: Path) -> None:
    """The save is complete: drop its journal (the commit point)."""
    root = Path(root)
    journal = root / JOURNAL
    dead = root / (JOURNAL + ".done")
    os.replace(journal, dead)
    _fsync_dir(root)
    shutil.rmtree(dead, ignore_errors=True)


def pending(root: Path) -> bool:
    """Whether a save of ``root`` was interrupted (its journal is still there)."""
    return (Path(root) / JOURNAL).is_dir()


def rollback(root: Path) -> list[Path]:
    """Undo an interrupted save: restore LeRobot's bookkeeping and delete every file the save added.
    Returns the paths removed or restored (nothing without a journal)."""
    root = Path(root)
    journal = root / JOURNAL
    changed: list[Path] = []
    shutil.rmtree(root / PENDING, ignore_errors=True)  # a journal never completed: the save had not begun
    shutil.rmtree(root / (JOURNAL + ".done"), ignore_errors=True)  # a committed save's journal, half removed
    if not journal.is_dir():
        return changed
    manifest = json.loads((journal / "manifest.json").read_text())
    keep = set(manifest["files"])
    for name in _files(root):
        if name not in keep:
            (root / name).unlink()
            changed.append(root / name)
    for name in BOOKKEEPING:
        dst = root / name
        saved = journal / name.replace("/", "__")
        if name in manifest["bookkeeping"]:
            tmp = dst.with_name(dst.name + ".restore")
            shutil.copyfile(saved, tmp)
            os.replace(tmp, dst)
            changed.append(dst)
        elif dst.exists():  # created by the interrupted save
            dst.unlink()
            changed.append(dst)
    shutil.rmtree(journal)
    logger.warning("rolled back an interrupted episode save in %s (%d files)", root, len(changed))
    return changed
