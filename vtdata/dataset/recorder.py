"""Frames -> LeRobot v3 episodes, written so that a crash never costs a finished episode.

LeRobot writes parquet footers only in ``finalize()``; a writer killed mid-file leaves a file no
reader can open. So every episode is its own write session: ``create``/``resume`` -> ``add_frame``
-> ``save_episode`` -> ``finalize``. Between episodes the folder is always a complete, loadable
dataset. SIGINT/SIGTERM arriving while an episode is being saved are held until the save is done;
a SIGKILL in that short window leaves files no episode references, which :func:`repair` removes
(``--resume`` runs it).

vtdata's metadata travels inside LeRobot's own files (see :mod:`vtdata.dataset.spec`): the
recording spec in the features of ``meta/info.json``, each episode's seed, mode and outcome as
per-frame columns. There is no sidecar to keep in step.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from vtdata.dataset import journal, schema
from vtdata.dataset.codecs import video_encoder
from vtdata.dataset.lock import FolderLock
from vtdata.dataset.reader import EpisodeRecord, VtDataset, is_dataset
from vtdata.dataset.spec import RecordingSpec
from vtdata.errors import DatasetExists, DiskFull, SchemaMismatch, VtdataError

logger = logging.getLogger(__name__)

EXIST_POLICIES = ("error", "resume", "overwrite")


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT/SIGTERM until the block ends, then deliver them (main thread only)."""
    received: list[int] = []

    def hold(signum: int, _frame: object) -> None:
        received.append(signum)

    try:
        previous = {signum: signal.signal(signum, hold) for signum in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread: nothing to defer
        yield
        return
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for number in received:
            signal.raise_signal(number)


def settle(root: Path) -> list[Path]:
    """Settle an interrupted save: keep it when it had written everything and only its commit was left
    (the folder checks sound, as :func:`vtdata.dataset.check.check_dataset` sees it: then every reader
    already saw the episode, and a resume keeps it), else roll it back. Returns the paths removed or
    restored (none when the save is kept or there was none)."""
    from vtdata.dataset.check import check_dataset

    root = Path(root)
    if not journal.pending(root):
        return journal.rollback(root)  # only clears a never-completed or half-removed journal
    try:
        complete = check_dataset(root) == []
    except Exception:  # a half-written folder may fail in any way: not complete
        complete = False
    if complete:
        logger.info("%s: the interrupted save had written its episode whole; keeping it", root)
        journal.commit(root)
        return []
    return journal.rollback(root)


def repair(root: Path) -> list[Path]:
    """Settle an interrupted save and remove what it left behind; return the paths removed or restored.

    Settles the save's journal (:func:`settle`, :mod:`vtdata.dataset.journal`), then keeps exactly the
    data and video files that LeRobot's episode metadata references.
    """
    root = Path(root)
    removed: list[Path] = settle(root)
    for leftover in (root / "images",):
        if leftover.exists():
            shutil.rmtree(leftover)
            removed.append(leftover)
    meta = VtDataset(root).lerobot_meta
    keep: set[Path] = set()
    if meta.episodes is not None:
        for ep in meta.episodes:
            keep.add(root / meta.data_path.format(chunk_index=ep["data/chunk_index"], file_index=ep["data/file_index"]))
            for key in meta.video_keys:
                keep.add(
                    root
                    / meta.video_path.format(
                        video_key=key,
                        chunk_index=ep[f"videos/{key}/chunk_index"],
                        file_index=ep[f"videos/{key}/file_index"],
                    )
                )
    for pattern in ("data/*/*.parquet", "videos/*/*/*.mp4"):
        for path in root.glob(pattern):
            if path not in keep:
                path.unlink()
                removed.append(path)
    removed += _remove_temporaries(root)
    if removed:
        logger.warning("Removed %d file(s) left by an interrupted save in %s", len(removed), root)
    return removed


def _remove_temporaries(root: Path) -> list[Path]:
    """Delete the streaming encoder's temporary folders (``tmp*`` under the dataset root)."""
    removed = []
    for path in Path(root).glob("tmp*"):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


def check_output(root: Path, exist: str) -> None:
    """Refuse a non-empty ``root`` unless resuming or overwriting a dataset (cheap; run before
    building a simulation)."""
    if exist not in EXIST_POLICIES:
        raise VtdataError(f"exist must be one of {EXIST_POLICIES}, got {exist!r}")
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise VtdataError(f"{root} exists and is not a folder")
    has_files = root.exists() and any(root.iterdir())
    if has_files and exist == "error":
        raise DatasetExists(
            f"{root} already exists and is not empty. Pass --resume to add episodes to it, "
            "--overwrite to replace it, or choose another --out folder."
        )
    if has_files and exist == "overwrite" and not is_dataset(root):
        raise VtdataError(
            f"{root} is not a dataset (no meta/info.json), so --overwrite will not delete it; "
            "remove it yourself or choose another --out folder"
        )
    if exist == "resume" and not has_files:
        raise VtdataError(f"--resume given but {root} holds no dataset; drop --resume to create one")
    _check_writable(root)


def _check_writable(root: Path) -> None:
    """Fail now, not after simulating an episode, when ``root`` cannot be created or written."""
    import tempfile

    base = root
    while not base.exists() and base != base.parent:
        base = base.parent
    try:
        probe = tempfile.mkdtemp(prefix=".vtdata-probe-", dir=base if base.is_dir() else base.parent)
        os.rmdir(probe)
    except OSError as exc:
        raise VtdataError(f"cannot write {root}: {base} is not writable ({exc.strerror or exc})") from None


def spec_problems(have: RecordingSpec, want: RecordingSpec) -> list[str]:
    """Every way in which the recording ``want`` differs from ``have`` (features, rate, settings)."""
    a, b = schema.signature(have.features), schema.signature(want.features)
    problems = [
        f"{k}: dataset has {a.get(k)}, recording needs {b.get(k)}"
        for k in sorted(set(a) | set(b))
        if a.get(k) != b.get(k)
    ]
    if have.fps != want.fps:
        problems.append(f"fps: dataset has {have.fps}, recording needs {want.fps}")
    problems += [f"recording {d}" for d in have.info.differences(want.info)]
    return problems


class Recorder:
    """Writes episodes into a LeRobot dataset folder, one complete write session per episode.

    Args:
        root: Dataset folder.
        spec: The recording's features, configuration and tactile backgrounds (stored on creation,
            compared whole on resume).
        exist: What to do when ``root`` already holds files: ``error``, ``resume`` or ``overwrite``.
        encoder_threads: Threads per video encoder (one by default, measured fastest here for
            these small frames; ``None`` lets the codec decide).
        streaming: Encode videos while frames arrive (LeRobot's streaming encoder) instead of
            writing PNG frames and encoding them at ``save_episode``; measured faster here.
        buffer_episodes: Keep an episode's frames in memory and hand them to LeRobot at
            ``save_episode`` (the default), so simulation and encoding do not compete for the GIL;
            ``False`` feeds LeRobot frame by frame (for live sources that must not hold an episode).
        sequential_encoding: With ``streaming``, encode the cameras one after another in the calling
            thread (:class:`vtdata.dataset.encoding.SequentialVideoEncoder`) instead of LeRobot's
            thread per camera; the dataset written is the same format.
    """

    def __init__(
        self,
        root: Path,
        spec: RecordingSpec,
        exist: str = "error",
        encoder_threads: int | None = 1,
        streaming: bool = True,
        buffer_episodes: bool = True,
        sequential_encoding: bool = True,
    ) -> None:
        import av
        import lerobot.datasets.lerobot_dataset  # noqa: F401  (a few seconds: pay it before the first episode)

        av.logging.set_level(av.logging.ERROR)  # x264 prints its statistics at INFO
        av.logging.set_libav_level(av.logging.ERROR)
        self.root = Path(root)
        self.spec = spec
        self.features = spec.lerobot_features()
        self.repo_id = f"vtdata/{self.root.name or 'dataset'}"
        check_output(self.root, exist)
        self.lock: FolderLock | None = FolderLock(self.root)  # one writer at a time, until close()
        self._dataset: Any = None
        self._frames = 0
        self._rgb_encoder = video_encoder(spec.info.codec)
        self._encoder_threads = encoder_threads
        self._streaming = streaming
        self._buffer_episodes = buffer_episodes
        self._sequential_encoding = sequential_encoding
        self._pending: list[dict] = []
        has_files = self.root.exists() and any(self.root.iterdir())
        if has_files and exist == "overwrite":
            shutil.rmtree(self.root)
            has_files = False
        self.infos: list[EpisodeRecord] = []
        if has_files and journal.pending(self.root):  # an interrupted save first, so that it loads
            settle(self.root)
        if has_files and is_dataset(self.root) and _empty(self.root):  # a first episode that never completed
            shutil.rmtree(self.root)
            has_files = False
        if has_files:
            self._check_resumable()
            repair(self.root)
            self.infos = list(VtDataset(self.root).episodes())
        elif self.root.exists():
            self.root.rmdir()
        self._exists = has_files

    @property
    def num_episodes(self) -> int:
        return len(self.infos)

    def _check_resumable(self) -> None:
        if not is_dataset(self.root):
            raise VtdataError(f"{self.root} is not empty but has no meta/info.json: it is not a dataset to resume")
        dataset = VtDataset(self.root)
        if dataset.legacy:
            raise VtdataError(
                f"{self.root} was written by an earlier vtdata (metadata in meta/vtdata/); "
                f"run `vtdata upgrade {self.root}` once, then --resume"
            )
        problems = spec_problems(dataset.spec, self.spec)
        if problems:
            hint = ""
            if any(p.startswith("recording env.") for p in problems):
                hint = " (record with the dataset's simulation settings: the flags of those names, e.g. --hand-visual mesh)"
            raise SchemaMismatch(f"Cannot resume {self.root}: " + "; ".join(problems) + hint)

    def begin_episode(self) -> None:
        """Open a write session for the next episode."""
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        from vtdata.dataset import write_session
        from vtdata.dataset.encoding import VtdataLeRobotDataset

        if self._dataset is not None:
            raise VtdataError("begin_episode called twice without save_episode or discard_episode")
        dataset_class = VtdataLeRobotDataset if self._sequential_encoding else LeRobotDataset
        common = {
            "streaming_encoding": self._streaming,
            "rgb_encoder": self._rgb_encoder,
            "encoder_threads": self._encoder_threads,
            # LeRobot drops frames when an encoder queue is full; never let it: one episode fits.
            "encoder_queue_maxsize": 100_000,
            "image_writer_threads": 0 if self._streaming else 2,
        }
        if self._exists:
            self._dataset = write_session.resume(dataset_class, self.repo_id, self.root, **common)
        else:
            self._dataset = dataset_class.create(
                self.repo_id,
                self.spec.fps,
                self.features,
                root=self.root,
                robot_type=self.spec.robot_type,
                use_videos=True,
                **common,
            )
            self._exists = True
        journal.begin(self.root)  # from here until commit, a kill leaves the folder as it was
        self._frames = 0

    def add_frame(self, frame: dict) -> None:
        """Add one frame to the current episode (validated against the features, every problem at
        once; the per-episode columns are added at :meth:`save_episode`)."""
        schema.validate_frame(frame, self.spec.features)
        if self._buffer_episodes:
            self._pending.append(frame)
            return
        if self._dataset is None:
            self.begin_episode()
        self._feed({**frame, **schema.episode_columns(0, "", False)})  # placeholders, set when saved

    def _feed(self, frame: dict) -> None:
        assert self._dataset is not None
        strings = ("task", schema.EPISODE_MODE_KEY, schema.PHASE_KEY)
        self._dataset.add_frame({k: (np.asarray(v) if k not in strings else v) for k, v in frame.items()})
        self._frames += 1

    def discard_episode(self) -> None:
        """Drop the frames of the current episode; the folder stays as it was before it."""
        self._pending.clear()
        if self._dataset is None:
            return
        with deferred_signals():
            self._dataset.clear_episode_buffer()
            self._dataset.finalize()
            self._dataset = None
            _remove_temporaries(self.root)
            journal.rollback(self.root)
            if _empty(self.root):  # nothing was ever saved: no dataset
                shutil.rmtree(self.root)
                self._exists = False

    def save_episode(self, seed: int, mode: str, success: bool) -> EpisodeRecord:
        """Write the current episode and make the folder a complete dataset again."""
        if self._dataset is None and not self._pending:
            raise VtdataError("save_episode called with no frames")
        columns = schema.episode_columns(seed, mode, success)
        with deferred_signals():
            try:
                if self._pending:  # buffered episode: open the write session and hand LeRobot every frame
                    self.begin_episode()
                    for frame in self._pending:
                        self._feed({**frame, **columns})
                    self._pending.clear()
                else:  # fed frame by frame: fill in the per-episode columns now that they are known
                    buffer = self._dataset.writer.episode_buffer
                    for key, value in columns.items():
                        buffer[key] = [value] * len(buffer[key])
                info = EpisodeRecord(
                    self.num_episodes, int(seed), self.spec.info.task, mode, bool(success), self._frames
                )
                try:
                    self._dataset.save_episode()
                finally:
                    self._dataset.finalize()
                    self._dataset = None
            except BaseException as exc:  # (a full disk, say): the folder goes back to before the episode
                self._undo()
                if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
                    raise DiskFull(f"no space left on the device of {self.root} while saving an episode "
                                   f"({_free(self.root)} free); the dataset is as it was before it: free space "
                                   "and run again with --resume") from None  # fmt: skip
                raise
            journal.commit(self.root)  # the episode is in
            self.infos.append(info)
            _remove_temporaries(self.root)
        return info

    def _undo(self) -> None:
        self._pending.clear()
        self._dataset = None
        _remove_temporaries(self.root)
        journal.rollback(self.root)
        if self.root.exists() and _empty(self.root):
            shutil.rmtree(self.root)
            self._exists = False

    def close(self) -> None:
        """Release the folder (the lock; a write session still open is discarded)."""
        if self._dataset is not None:
            self.discard_episode()
        self._pending.clear()
        if self.lock is not None:
            self.lock.release()
            self.lock = None

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _free(root: Path) -> str:
    """Free space on ``root``'s file system, readable."""
    path = Path(root)
    while not path.exists() and path != path.parent:
        path = path.parent
    return f"{shutil.disk_usage(path).free / 1e6:.1f} MB"


def _empty(root: Path) -> bool:
    """Whether a dataset folder holds no episode (only what LeRobot's ``create`` writes)."""
    try:
        return VtDataset(root).total_episodes == 0 and not any((Path(root) / "data").glob("*/*.parquet"))
    except VtdataError:
        return False
