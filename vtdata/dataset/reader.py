"""The one reader of a vtdata dataset folder: LeRobot's metadata, vtdata's recording spec, per-episode
records, tactile backgrounds, decoded episodes, and where derived files (encoders, latents) live.

Nothing else in vtdata, vtwm or viz opens ``meta/info.json`` or spells the layout.
"""

from __future__ import annotations

import functools
import json
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from teleop.env_config import EnvConfig
from vtdata.dataset import legacy, schema
from vtdata.dataset.spec import RecordingInfo, RecordingSpec
from vtdata.errors import MetadataMissing, NotADataset, SchemaMismatch, VtdataError

logger = logging.getLogger(__name__)

INFO_FILE = Path("meta") / "info.json"
ENCODERS_DIR = "encoders"  # the dataset's trained offline encoders
LATENTS_DIR = "latents"  # latent caches, one folder per encoder identity
RAW_DIR = "raw"  # raw MCAP logs of `vtdata record --raw-log`


def is_dataset(root: Path) -> bool:
    """Whether ``root`` holds a LeRobot dataset's ``meta/info.json``."""
    return (Path(root) / INFO_FILE).is_file()


def raw_log_path(root: Path, episode: int) -> Path:
    """Where ``vtdata record --raw-log`` writes episode ``episode``'s MCAP log."""
    return Path(root) / RAW_DIR / f"episode_{episode:06d}.mcap"


@dataclass(frozen=True)
class EpisodeRecord:
    """What vtdata knows about one episode beside its frames.

    Attributes:
        index: LeRobot episode index.
        seed: Seed the episode was simulated from (0 for a rig).
        task: Task registry name.
        mode: Demonstrator mode that produced it (``success`` or a failure mode, ``teleop*``, ``rig``).
        success: The episode's outcome (the task predicate at its end, or a teleoperator's mark).
        length: Number of frames.
    """

    index: int
    seed: int
    task: str
    mode: str
    success: bool
    length: int


@dataclass
class Episode:
    """One episode's frames.

    Attributes:
        record: Its per-episode record.
        columns: Per-frame values by feature key (``(T, ...)`` arrays), LeRobot's own columns included.
        videos: Decoded RGB frames ``uint8 (T, H, W, 3)`` by camera key (those asked for).
    """

    record: EpisodeRecord
    columns: dict[str, np.ndarray]
    videos: dict[str, np.ndarray]

    @property
    def length(self) -> int:
        return len(self.columns["frame_index"])


class VtDataset:
    """A vtdata dataset folder (LeRobot v3), read-only.

    Args:
        root: The dataset folder.

    Raises:
        NotADataset: ``root`` holds no readable ``meta/info.json``.
    """

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        path = self.root / INFO_FILE
        if not path.is_file():
            raise NotADataset(f"{self.root} is not a LeRobot dataset (no {INFO_FILE})")
        try:
            self.info: dict[str, Any] = json.loads(path.read_text())
            self.features: dict[str, dict] = dict(self.info["features"])
            self.fps = int(self.info["fps"])
            self.total_episodes = int(self.info.get("total_episodes", 0))
            self.total_frames = int(self.info.get("total_frames", 0))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise NotADataset(f"{path} is unreadable or malformed ({type(exc).__name__}: {exc})") from None
        self.robot_type: str | None = self.info.get("robot_type")
        self.repo_id = f"vtdata/{self.root.name or 'dataset'}"

    def __repr__(self) -> str:
        return f"VtDataset({str(self.root)!r}, episodes={self.total_episodes}, frames={self.total_frames})"

    # --- features -------------------------------------------------------------------------------
    @property
    def video_keys(self) -> list[str]:
        return [k for k, v in self.features.items() if v.get("dtype") == "video"]

    @property
    def fingers(self) -> list[str]:
        """The tactile sensors, in feature order (the order of a latent cache's tactile tokens)."""
        return schema.fingers_of(self.features)

    def feature_names(self, key: str) -> list[str]:
        names = self.features.get(key, {}).get("names")
        return list(names) if isinstance(names, list | tuple) else []

    @property
    def objects(self) -> list[str]:
        """Task objects, in ``observation.environment_state`` order."""
        return schema.object_names(self.feature_names(schema.ENV_KEY))

    # --- vtdata's recording metadata ------------------------------------------------------------
    @property
    def legacy(self) -> bool:
        """Written by an earlier release (metadata in ``meta/vtdata/``, not in the features)."""
        return RecordingSpec.from_features(self.features, self.fps, self.robot_type) is None and legacy.has_sidecar(
            self.root
        )

    @functools.cached_property
    def spec(self) -> RecordingSpec:
        """The recording spec (features, configuration, backgrounds).

        Raises:
            MetadataMissing: The dataset carries no vtdata metadata (with how to restore it).
        """
        spec = RecordingSpec.from_features(self.features, self.fps, self.robot_type)
        if spec is not None:
            return spec
        if legacy.has_sidecar(self.root):
            return legacy.read_spec(self.root, self.features, self.fps, self.robot_type)
        raise MetadataMissing(
            f"{self.root} is a LeRobot dataset without vtdata's recording metadata (features['action']['vtdata']). "
            "Either it was not recorded by vtdata, or it was recorded by vtdata < 0.2 (metadata in meta/vtdata/) and "
            "then edited by a LeRobot tool, which drops that folder: run `vtdata upgrade` on the unedited original "
            "and edit that again, or copy the original's meta/vtdata/ folder into this one if it holds the same episodes"
        )

    @property
    def recording(self) -> RecordingInfo:
        return self.spec.info

    @property
    def task(self) -> str:
        """The task registry name the episodes were recorded for."""
        return self.recording.task

    @property
    def instruction(self) -> str:
        return self.recording.instruction

    def env_config(self, **overrides: Any) -> EnvConfig:
        """The recording's simulation settings (``overrides`` replace fields, e.g. ``render_tactile``).

        Raises:
            VtdataError: The dataset was not simulated (a rig import).
        """
        import dataclasses

        if self.recording.env is None:
            raise VtdataError(
                f"{self.root} was imported from a real rig ({self.recording.source}); it has no simulation"
            )
        return dataclasses.replace(self.recording.env, **overrides)

    @property
    def backgrounds(self) -> dict[str, np.ndarray]:
        """Each tactile sensor's no-contact image ``uint8 (H, W, 3)`` (those recorded)."""
        return self.spec.backgrounds

    def background(self, finger: str) -> np.ndarray:
        """One sensor's no-contact image; raises naming the sensors that have one."""
        if finger not in self.backgrounds:
            raise MetadataMissing(
                f"{self.root} has no tactile background for {finger!r} (recorded for: {', '.join(self.backgrounds) or 'none'})"
            )
        return self.backgrounds[finger]

    # --- per-episode records --------------------------------------------------------------------
    def episodes(self) -> list[EpisodeRecord]:
        """Every episode's record, by index."""
        return self._records

    @functools.cached_property
    def _records(self) -> list[EpisodeRecord]:
        if self.legacy:
            rows = legacy.read_episode_rows(self.root)
            lengths = self._lengths()
            out = []
            for r in rows:
                index = int(r["episode_index"])
                if index < self.total_episodes:
                    length = int(lengths.get(index, r["length"]))
                    out.append(
                        EpisodeRecord(index, int(r["seed"]), str(r["task"]), str(r["mode"]), bool(r["success"]), length)
                    )
            return out
        missing = [k for k in schema.EPISODE_KEYS if k not in self.features]
        if missing:
            raise MetadataMissing(
                f"{self.root} lacks the per-episode column(s) {missing} (removed by an edit?); "
                "record the episodes again or restore them from the unedited dataset"
            )
        cols = self.read_columns(["episode_index", *schema.EPISODE_KEYS])
        episode = np.asarray(cols["episode_index"])
        if not len(episode):
            return []
        starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
        counts = np.diff(np.r_[starts, len(episode)])
        task = self.task
        return [
            EpisodeRecord(
                int(episode[s]),
                int(np.asarray(cols[schema.EPISODE_SEED_KEY][s]).reshape(-1)[0]),
                task,
                str(cols[schema.EPISODE_MODE_KEY][s]),
                bool(np.asarray(cols[schema.EPISODE_SUCCESS_KEY][s]).reshape(-1)[0]),
                int(n),
            )
            for s, n in zip(starts, counts, strict=True)
        ]

    def _lengths(self) -> dict[int, int]:
        episode = np.asarray(self.read_columns(["episode_index"])["episode_index"])
        values, counts = np.unique(episode, return_counts=True)
        return dict(zip(values.tolist(), counts.tolist(), strict=True))

    def record(self, index: int) -> EpisodeRecord:
        self.check_episode(index)
        return self.episodes()[index]

    def check_episode(self, index: int) -> None:
        if not 0 <= index < self.total_episodes:
            valid = f"0..{self.total_episodes - 1}" if self.total_episodes else "none (the dataset is empty)"
            raise VtdataError(f"Episode {index} does not exist in {self.root}: valid episodes are {valid}")

    # --- frames ---------------------------------------------------------------------------------
    def data_files(self) -> list[Path]:
        return sorted((self.root / "data").glob("*/*.parquet"))

    def read_columns(self, columns: Sequence[str]) -> dict[str, np.ndarray]:
        """Per-frame columns of every episode, in file order (episode, then frame, for vtdata's
        datasets). Object columns (lists, strings) come as arrays of per-frame values."""
        import pyarrow.parquet as pq

        files = self.data_files()
        if not files:
            raise NotADataset(f"{self.root} has no data files (data/*/*.parquet)")
        parts: dict[str, list[np.ndarray]] = {c: [] for c in columns}
        for path in files:
            try:
                table = pq.read_table(path, columns=list(columns))
            except Exception as exc:  # damaged file, missing column
                raise VtdataError(f"{path}: unreadable ({type(exc).__name__}: {str(exc)[:200]})") from None
            for c in columns:
                parts[c].append(_column(table.column(c).to_pylist()))
        return {c: np.concatenate(v) if v else np.zeros(0) for c, v in parts.items()}

    @functools.cached_property
    def lerobot_meta(self) -> Any:
        """LeRobot's own metadata object (episodes table, tasks, stats)."""
        from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

        try:
            return LeRobotDatasetMetadata(self.repo_id, root=self.root)
        except Exception as exc:
            raise NotADataset(
                f"{self.root}: LeRobot cannot load its metadata ({type(exc).__name__}: {str(exc)[:300]})"
            ) from None

    def episode(self, index: int, videos: Iterable[str] | None = None) -> Episode:
        """One episode's columns and decoded videos (all cameras by default; ``videos=()`` none)."""
        import pyarrow.parquet as pq

        self.check_episode(index)
        meta = self.lerobot_meta
        ep = meta.episodes[index]
        path = self.root / meta.data_path.format(chunk_index=ep["data/chunk_index"], file_index=ep["data/file_index"])
        try:
            table = pq.read_table(path, filters=[("episode_index", "=", index)])
        except Exception as exc:
            raise VtdataError(f"{path}: unreadable ({type(exc).__name__}: {str(exc)[:200]})") from None
        columns = {name: _column(table.column(name).to_pylist()) for name in table.column_names}
        length = len(columns["frame_index"])
        decoded = {}
        for key in self.video_keys if videos is None else list(videos):
            if key not in self.video_keys:
                raise VtdataError(f"{self.root} has no camera {key!r}; cameras: {', '.join(self.video_keys)}")
            video = self.root / meta.video_path.format(
                video_key=key, chunk_index=ep[f"videos/{key}/chunk_index"], file_index=ep[f"videos/{key}/file_index"]
            )
            frames = decode_video(
                video, float(ep[f"videos/{key}/from_timestamp"]), float(ep[f"videos/{key}/to_timestamp"])
            )
            if len(frames) < length:
                raise VtdataError(
                    f"{video}: holds {len(frames)} frames of episode {index}, which has {length}; the video is damaged"
                )
            decoded[key] = frames[:length]
        return Episode(self.episodes()[index], columns, decoded)

    # --- files derived from the dataset ---------------------------------------------------------
    def encoder_path(self, name: str) -> Path:
        """Where ``vtdata train-encoder`` keeps the offline encoder ``name`` (``scene``, ``tactile``)."""
        return self.root / ENCODERS_DIR / f"{name}.pt"

    @property
    def latents_dir(self) -> Path:
        return self.root / LATENTS_DIR


def _column(values: list) -> np.ndarray:
    if values and isinstance(values[0], str):
        return np.array(values, dtype=object)
    try:
        return np.asarray(values)
    except ValueError:  # ragged
        return np.array(values, dtype=object)


def decode_video(path: Path, start: float, end: float) -> np.ndarray:
    """RGB frames ``uint8 (T, H, W, 3)`` of ``path`` whose time lies in ``[start, end)`` [s], in order
    (seeks to the keyframe before ``start`` first, so a late episode in a long file decodes fast)."""
    import av

    frames = []
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            if start > 0 and stream.time_base is not None:
                container.seek(int(max(0.0, start - 0.5) / stream.time_base), stream=stream, backward=True)
            for frame in container.decode(stream):
                t = float(frame.time) if frame.time is not None else 0.0
                if t >= end - 1e-3:
                    break
                if t >= start - 1e-3:
                    frames.append(frame.to_ndarray(format="rgb24"))
    except FileNotFoundError:
        raise VtdataError(f"{path}: the video file is missing") from None
    except (av.error.FFmpegError, ValueError) as exc:
        raise VtdataError(f"{path}: undecodable video ({exc})") from None
    if not frames:
        raise VtdataError(f"{path}: no frames between {start:.3f} s and {end:.3f} s; the video is damaged")
    return np.stack(frames)


def dataset_for_task(roots: Sequence[Path], task: str) -> Path | None:
    """The first of ``roots`` recorded for ``task`` (None when none was)."""
    for root in roots:
        try:
            if VtDataset(root).task == task:
                return Path(root)
        except (MetadataMissing, SchemaMismatch):
            continue
    return None
