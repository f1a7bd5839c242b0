"""Frames -> LeRobot v3 episodes, written so that a crash never costs a finished episode.

LeRobot writes parquet footers only in ``finalize()``; a writer killed mid-file leaves a file no
reader can open. So every episode is its own write session: ``create``/``resume`` -> ``add_frame``
-> ``save_episode`` -> ``finalize``. Between episodes the folder is always a complete, loadable
dataset. SIGINT/SIGTERM arriving while an episode is being saved are held until the save is done;
a SIGKILL in that short window leaves files no episode references, which :func:`repair` removes
(``--resume`` runs it).
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import signal
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vtdata.errors import DatasetExists, SchemaMismatch, VtdataError
from vtdata.schema import validate_frame

logger = logging.getLogger(__name__)

SIDECAR_DIR = "meta/vtdata"
EPISODES_FILE = f"{SIDECAR_DIR}/episodes.jsonl"
RECORDING_FILE = f"{SIDECAR_DIR}/recording.json"
EXIST_POLICIES = ("error", "resume", "overwrite")
LEROBOT_DEFAULT_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")


@dataclass
class EpisodeInfo:
    """What vtdata keeps about an episode beside LeRobot's metadata.

    Attributes:
        episode_index: LeRobot episode index.
        seed: Seed the episode was simulated from.
        task: Registry name of the task.
        mode: Demonstrator mode that produced it (``success`` or a failure mode).
        success: Task predicate at the episode's last frame.
        length: Number of frames.
    """

    episode_index: int
    seed: int
    task: str
    mode: str
    success: bool
    length: int


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT/SIGTERM until the block ends, then deliver them (main thread only)."""
    received: list[int] = []

    def hold(signum: int, _frame: Any) -> None:
        received.append(signum)

    try:
        previous = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread: nothing to defer
        yield
        return
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in received:
            signal.raise_signal(s)


def read_episode_infos(root: Path) -> list[EpisodeInfo]:
    path = Path(root) / EPISODES_FILE
    if not path.is_file():
        return []
    infos = []
    for line in path.read_text().splitlines():
        if line.strip():
            infos.append(EpisodeInfo(**json.loads(line)))
    return infos


def _write_episode_infos(root: Path, infos: list[EpisodeInfo]) -> None:
    path = Path(root) / EPISODES_FILE
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(asdict(i)) + "\n" for i in infos))
    tmp.replace(path)


def _feature_signature(features: dict[str, dict]) -> dict[str, tuple]:
    return {k: (v["dtype"], tuple(v["shape"])) for k, v in features.items()}


def repair(root: Path) -> list[Path]:
    """Remove what an interrupted save left behind; return the removed paths.

    Keeps exactly the data and video files that LeRobot's episode metadata references, and the
    vtdata episode records of episodes that exist.
    """
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    root = Path(root)
    removed: list[Path] = []
    for leftover in (root / "images",):
        if leftover.exists():
            shutil.rmtree(leftover)
            removed.append(leftover)
    try:
        meta = LeRobotDatasetMetadata("vtdata/local", root=root)
    except Exception as exc:
        raise VtdataError(f"{root} is not a loadable LeRobot dataset ({exc}); it cannot be resumed") from exc
    keep: set[Path] = set()
    episodes = meta.episodes
    if episodes is not None:
        for ep in episodes:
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
    infos = read_episode_infos(root)
    kept = [i for i in infos if i.episode_index < meta.total_episodes]
    if len(kept) != len(infos):
        _write_episode_infos(root, kept)
    if removed:
        logger.warning("Removed %d file(s) left by an interrupted save in %s", len(removed), root)
    return removed


VIDEO_CODECS = ("libsvtav1", "h264")


def video_encoder(codec: str, crf: int | None = None) -> Any:
    """LeRobot RGB encoder settings for ``codec``.

    ``h264`` (vtdata's default): x264 ``ultrafast`` at CRF 23 with LeRobot's GOP of 2. Measured on a
    push episode against ``veryfast``: 1.5x the bytes (3.5 vs 2.0 KB per scene frame, 0.4 vs 0.3 KB
    per tactile frame), higher PSNR (39.9 vs 37.9 dB scene, 40.7 vs 40.4 dB tactile), about half
    the encoding time. ``libsvtav1`` is LeRobot's default (smaller files, slower here).
    """
    from lerobot.configs.video import RGBEncoderConfig

    if codec not in VIDEO_CODECS:
        raise VtdataError(f"Unknown video codec {codec!r}. Available codecs: {', '.join(VIDEO_CODECS)}")
    if codec == "h264":
        return RGBEncoderConfig(vcodec="h264", crf=23 if crf is None else crf, preset="ultrafast")
    return RGBEncoderConfig(vcodec="libsvtav1", **({} if crf is None else {"crf": crf}))


def _remove_temporaries(root: Path) -> list[Path]:
    """Delete the streaming encoder's temporary folders (``tmp*`` under the dataset root)."""
    removed = []
    for path in Path(root).glob("tmp*"):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


def check_output(root: Path, exist: str) -> None:
    """Refuse a non-empty ``root`` unless resuming or overwriting (cheap; run before building a sim)."""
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
    if exist == "resume" and not has_files:
        raise VtdataError(f"--resume given but {root} holds no dataset; drop --resume to create one")


class Recorder:
    """Writes episodes into a LeRobot dataset folder, one complete write session per episode.

    Args:
        root: Dataset folder.
        features: LeRobot feature spec (from :func:`vtdata.schema.build_features`).
        fps: Frame rate [Hz].
        robot_type: Stored in LeRobot's ``info.json``.
        exist: What to do when ``root`` already holds files: ``error``, ``resume`` or ``overwrite``.
        recording_info: JSON-serialisable description of the recording setup (sensor config, ...),
            stored in ``meta/vtdata/recording.json`` on creation.
        sidecar_files: Extra files (name -> bytes) stored under ``meta/vtdata/`` on creation.
        rgb_encoder: LeRobot ``RGBEncoderConfig``; ``None`` takes LeRobot's default (SVT-AV1).
        encoder_threads: Threads per video encoder (one by default, measured fastest here for
            these small frames; ``None`` lets the codec decide).
        streaming: Encode videos while frames arrive (LeRobot's streaming encoder) instead of
            writing PNG frames and encoding them at ``save_episode``; measured faster here.
        buffer_episodes: Keep an episode's frames in memory and hand them to LeRobot at
            ``save_episode`` (the default), so simulation and encoding do not compete for the GIL;
            ``False`` feeds LeRobot frame by frame (for live sources that must not hold an episode).
        sequential_encoding: With ``streaming``, encode the cameras one after another in the calling
            thread (:class:`vtdata.encoding.SequentialVideoEncoder`) instead of LeRobot's thread
            per camera; the dataset written is the same format.
    """

    def __init__(
        self,
        root: Path,
        features: dict[str, dict],
        fps: int,
        robot_type: str,
        exist: str = "error",
        recording_info: dict | None = None,
        sidecar_files: dict[str, bytes] | None = None,
        rgb_encoder: Any = None,
        encoder_threads: int | None = 1,
        streaming: bool = True,
        buffer_episodes: bool = True,
        sequential_encoding: bool = True,
    ) -> None:
        import av
        import lerobot.datasets.lerobot_dataset  # noqa: F401  (a few seconds: pay it before the first episode)

        av.logging.set_level(av.logging.ERROR)  # x264 prints its statistics at INFO
        self.root = Path(root)
        self.features = features
        self.fps = fps
        self.robot_type = robot_type
        self.repo_id = f"vtdata/{self.root.name or 'dataset'}"
        check_output(self.root, exist)
        self._dataset: Any = None
        self._frames = 0
        self._rgb_encoder = rgb_encoder
        self._encoder_threads = encoder_threads
        self._streaming = streaming
        self._buffer_episodes = buffer_episodes
        self._sequential_encoding = sequential_encoding
        self._pending: list[dict] = []
        has_files = self.root.exists() and any(self.root.iterdir())
        if has_files and exist == "overwrite":
            shutil.rmtree(self.root)
            has_files = False
        if has_files:
            self._check_resumable()
            repair(self.root)
        else:
            if self.root.exists():
                self.root.rmdir()
        self._exists = has_files
        self.infos = read_episode_infos(self.root) if has_files else []
        self._recording_info = recording_info or {}
        self._sidecar_files = sidecar_files or {}

    @property
    def num_episodes(self) -> int:
        return len(self.infos)

    def _check_resumable(self) -> None:
        info_path = self.root / "meta" / "info.json"
        if not info_path.is_file():
            raise VtdataError(f"{self.root} is not empty but has no meta/info.json: it is not a dataset to resume")
        info = json.loads(info_path.read_text())
        existing = {k: v for k, v in info.get("features", {}).items() if k not in LEROBOT_DEFAULT_FEATURES}
        want, have = _feature_signature(self.features), _feature_signature(existing)
        problems = [
            f"{k}: dataset has {have.get(k)}, recording needs {want.get(k)}"
            for k in sorted(set(want) | set(have))
            if want.get(k) != have.get(k)
        ]
        if info.get("fps") != self.fps:
            problems.append(f"fps: dataset has {info.get('fps')}, recording needs {self.fps}")
        if problems:
            raise SchemaMismatch(f"Cannot resume {self.root}: " + "; ".join(problems))

    def begin_episode(self) -> None:
        """Open a write session for the next episode."""
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        from vtdata.encoding import VtdataLeRobotDataset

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
            self._dataset = dataset_class.resume(self.repo_id, root=self.root, **common)
        else:
            self._dataset = dataset_class.create(
                self.repo_id,
                self.fps,
                self.features,
                root=self.root,
                robot_type=self.robot_type,
                use_videos=True,
                **common,
            )
            self._write_sidecar_files()
            self._exists = True
        self._frames = 0

    def add_frame(self, frame: dict) -> None:
        """Add one frame to the current episode (validated against the features, every problem at once)."""
        validate_frame(frame, self.features)
        if self._buffer_episodes:
            self._pending.append(frame)
            return
        if self._dataset is None:
            self.begin_episode()
        self._feed(frame)

    def _feed(self, frame: dict) -> None:
        assert self._dataset is not None
        self._dataset.add_frame({k: (np.asarray(v) if k != "task" else v) for k, v in frame.items()})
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

    def save_episode(self, seed: int, task: str, mode: str, success: bool) -> EpisodeInfo:
        """Write the current episode and make the folder a complete dataset again."""
        if self._dataset is None and not self._pending:
            raise VtdataError("save_episode called with no frames")
        with deferred_signals():
            if self._pending:  # buffered episode: open the write session and hand LeRobot every frame
                self.begin_episode()
                for frame in self._pending:
                    self._feed(frame)
                self._pending.clear()
            info = EpisodeInfo(self.num_episodes, seed, task, mode, bool(success), self._frames)
            try:
                self._dataset.save_episode()
            finally:
                self._dataset.finalize()
                self._dataset = None
            self.infos.append(info)
            _write_episode_infos(self.root, self.infos)
            _remove_temporaries(self.root)
        return info

    def _write_sidecar_files(self) -> None:
        side = self.root / SIDECAR_DIR
        side.mkdir(parents=True, exist_ok=True)
        (self.root / RECORDING_FILE).write_text(json.dumps(self._recording_info, indent=2, default=str))
        for name, payload in self._sidecar_files.items():
            (side / name).write_bytes(payload)
