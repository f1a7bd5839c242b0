"""Video encoding for the recorder: LeRobot's streaming-encoder interface, run in one thread.

LeRobot's ``StreamingVideoEncoder`` starts one Python thread per camera; each converts frames
through PIL, encodes them and updates running image statistics. With five video streams on a
two-core machine those threads and the simulation fight over the GIL, and encoding an episode took
more than twice as long as doing the same work in sequence (measured: ~43 vs ~18 ms per frame).
:class:`SequentialVideoEncoder` keeps the interface (``start_episode``, ``feed_frame``,
``finish_episode``, ``cancel_episode``, ``close``) and the output (an MP4 per camera encoded with
the dataset's encoder settings, and per-channel running statistics of the downsampled frames that
LeRobot's non-streaming path samples, ``sample_indices``), but encodes the cameras one after
another, one codec thread each, when the episode is saved.
:class:`VtdataLeRobotDataset` plugs it into ``LeRobotDataset.create/resume(streaming_encoding=True)``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import numpy as np
from lerobot.datasets.compute_stats import auto_downsample_height_width, sample_indices
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from vtdata.dataset.image_stats import ImageQuantileStats


def quiet_codecs() -> None:
    """Keep x264's per-file statistics (about a hundred lines per episode) off stderr: LeRobot restores
    FFmpeg's own log callback after its encodes, which prints at FFmpeg's level, so both are set."""
    av.logging.set_level(av.logging.ERROR)
    av.logging.set_libav_level(av.logging.ERROR)


class SequentialVideoEncoder:
    """Buffers an episode's frames per camera and encodes them, camera by camera, at the end.

    Args:
        fps: Frame rate [Hz].
        rgb_encoder: LeRobot ``RGBEncoderConfig`` (codec, pixel format, GOP, CRF, preset).
        encoder_threads: Codec threads (``None``: the codec decides; one measured fastest here).
        workers: Cameras encoded at once (default: two, or one when the process may use one core).
    """

    def __init__(self, fps: int, rgb_encoder: Any, encoder_threads: int | None = 1, workers: int | None = None) -> None:
        from lerobot.configs.video import rgb_encoder_defaults

        self.fps = fps
        self.encoder = rgb_encoder if rgb_encoder is not None else rgb_encoder_defaults()
        self.encoder_threads = encoder_threads
        self.workers = workers if workers is not None else min(2, len(os.sched_getaffinity(0)))
        self._frames: dict[str, list[np.ndarray]] = {}
        self._dirs: dict[str, Path] = {}
        self._episode_active = False
        self._closed = False

    def start_episode(self, video_keys: list[str], temp_dir: Path, depth_video_keys: list[str] | None = None) -> None:
        if depth_video_keys:
            raise ValueError(
                f"SequentialVideoEncoder encodes RGB only; depth keys {depth_video_keys} are not supported"
            )
        if self._episode_active:
            self.cancel_episode()
        self._frames = {key: [] for key in video_keys}
        self._dirs = {key: Path(tempfile.mkdtemp(dir=temp_dir)) for key in video_keys}
        self._episode_active = True

    def feed_frame(self, video_key: str, image: np.ndarray) -> None:
        if not self._episode_active:
            raise RuntimeError("No active episode. Call start_episode() first.")
        frame = np.asarray(image)
        if frame.ndim == 3 and frame.shape[0] in (1, 3) and frame.shape[-1] not in (1, 3):
            frame = frame.transpose(1, 2, 0)
        if frame.dtype != np.uint8:
            frame = (frame * 255).astype(np.uint8)
        self._frames[video_key].append(np.ascontiguousarray(frame))

    def _encoder_for(self, video_key: str) -> Any:
        """The stream's settings: tactile streams at their finer CRF (see ``codecs.tactile_crf``)."""
        import dataclasses

        from vtdata.dataset.codecs import TACTILE_CRF
        from vtdata.dataset.schema import TACTILE_PREFIX

        codec = {"libx264": "h264"}.get(self.encoder.vcodec, self.encoder.vcodec)
        if video_key.startswith(TACTILE_PREFIX) and codec in TACTILE_CRF:
            return dataclasses.replace(self.encoder, crf=TACTILE_CRF[codec])
        return self.encoder

    def _encode(self, video_key: str) -> tuple[Path, dict | None]:
        frames = self._frames[video_key]
        encoder = self._encoder_for(video_key)
        path = self._dirs[video_key] / f"{video_key.replace('/', '_')}_streaming.mp4"
        stats = ImageQuantileStats()  # LeRobot's RunningQuantileStats, same numbers, faster
        stat_frames = set(sample_indices(len(frames)))  # the frames LeRobot samples for image stats
        with av.open(str(path), "w") as container:
            stream = container.add_stream(
                encoder.vcodec,
                self.fps,
                options=encoder.get_codec_options(self.encoder_threads, as_strings=True),
            )
            stream.pix_fmt = encoder.pix_fmt
            stream.height, stream.width = frames[0].shape[:2]
            stream.time_base = Fraction(1, self.fps)
            for index, frame in enumerate(frames):
                video_frame = av.VideoFrame.from_ndarray(frame, format="rgb24")
                video_frame.pts = index
                video_frame.time_base = Fraction(1, self.fps)
                container.mux(stream.encode(video_frame))
                if index in stat_frames:
                    small = auto_downsample_height_width(frame.transpose(2, 0, 1))  # (C, h, w)
                    stats.update(small.transpose(1, 2, 0).reshape(-1, small.shape[0]))
            container.mux(stream.encode())
        return path, (stats.get_statistics() if len(frames) >= 2 else None)

    def finish_episode(self) -> dict[str, tuple[Path, dict | None]]:
        if not self._episode_active:
            raise RuntimeError("No active episode to finish.")
        quiet_codecs()
        with ThreadPoolExecutor(max_workers=self.workers) as pool:  # the codec releases the GIL
            results = dict(zip(self._frames, pool.map(self._encode, list(self._frames)), strict=True))
        self._frames = {}
        self._dirs = {}
        self._episode_active = False
        return results

    def cancel_episode(self) -> None:
        if not self._episode_active:
            return
        for folder in self._dirs.values():
            shutil.rmtree(folder, ignore_errors=True)
        self._frames = {}
        self._dirs = {}
        self._episode_active = False

    def close(self) -> None:
        if not self._closed:
            self.cancel_episode()
            self._closed = True


@contextlib.contextmanager
def embedding_only_images() -> Iterator[None]:
    """Within the block, LeRobot's writer skips ``embed_images`` for tables with no image feature.

    ``embed_images`` maps Hugging Face ``datasets``' ``embed_table_storage`` over the episode table row
    by row (0.5 s for a 190-frame push episode here) to embed image files into the Parquet rows; a
    table whose features hold no image (every camera a video) comes out of it with the same rows and
    features; only the fingerprint (``datasets``' cache key) that ``map`` stamps into the schema
    metadata is missing (``tests/test_encoding.py`` compares the two tables).
    """
    from datasets.features.features import require_storage_embed
    from lerobot.datasets import dataset_writer

    embed = dataset_writer.embed_images

    def embed_when_needed(dataset: Any) -> Any:
        if any(require_storage_embed(feature) for feature in dataset.features.values()):
            return embed(dataset)
        return dataset

    dataset_writer.embed_images = embed_when_needed
    try:
        yield
    finally:
        dataset_writer.embed_images = embed


@contextlib.contextmanager
def unhashed_tables() -> Iterator[None]:
    """Within the block, a new Hugging Face ``datasets.Dataset`` gets a random fingerprint instead of
    one hashed from its rows.

    LeRobot's writer builds each episode's table with ``Dataset.from_dict``, which pickles the whole
    table (through ``dill``) to hash it into the dataset's fingerprint, ``datasets``' cache key (0.1 s
    for a 195-frame push episode here, a tenth of the episode's save). The writer only converts that
    dataset back to an Arrow table and writes it, so the key is never read and the Parquet file is the
    same (``tests/test_encoding.py``). Random fingerprints are what ``datasets`` itself falls back on
    when a table cannot be hashed. Only where no feature is an image: ``embed_images``' ``map`` stamps
    the fingerprint it derives into the table's schema metadata.
    """
    from datasets import arrow_dataset
    from datasets.fingerprint import generate_random_fingerprint

    hashed = arrow_dataset.generate_fingerprint
    arrow_dataset.generate_fingerprint = lambda dataset: generate_random_fingerprint()
    try:
        yield
    finally:
        arrow_dataset.generate_fingerprint = hashed


class VtdataLeRobotDataset(LeRobotDataset):
    """A ``LeRobotDataset`` whose ``streaming_encoding=True`` uses :class:`SequentialVideoEncoder`.

    Only the writer differs; what it writes is a plain LeRobot v3 dataset. ``save_episode`` skips the
    image-embedding pass and the hashing of the episode table when no feature is an image
    (:func:`embedding_only_images`, :func:`unhashed_tables`).
    """

    def save_episode(self, episode_data: dict | None = None, parallel_encoding: bool = True) -> None:
        images = any(feature["dtype"] == "image" for feature in self.meta.features.values())
        with embedding_only_images(), contextlib.nullcontext() if images else unhashed_tables():
            super().save_episode(episode_data, parallel_encoding)

    @staticmethod
    def _build_streaming_encoder(
        fps: int, rgb_encoder: Any, depth_encoder: Any, encoder_queue_maxsize: int, encoder_threads: int | None
    ) -> SequentialVideoEncoder:
        return SequentialVideoEncoder(fps, rgb_encoder, encoder_threads)
