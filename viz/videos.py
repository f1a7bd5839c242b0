"""Rollout videos (MP4 files, as LeRobot's evaluation writes them) in Rerun: one entity per rollout,
its frames on a ``video_time`` timeline, with the rollout's outcome beside it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb


@dataclass
class RolloutVideo:
    """One rollout to show.

    Attributes:
        entity: Entity path (``<policy>/seed_<seed>``).
        path: The MP4 file.
        text: What it shows (policy, seed, outcome, length).
    """

    entity: str
    path: Path
    text: str


def videos_blueprint(videos: Sequence[RolloutVideo]) -> rrb.Blueprint:
    """A grid with one video view per rollout."""
    return rrb.Blueprint(rrb.Grid(*(rrb.Spatial2DView(origin=v.entity, name=v.entity) for v in videos)))


def log_videos(rec: rr.RecordingStream, videos: Sequence[RolloutVideo]) -> None:
    """Log each video as a Rerun video asset with a frame reference per decoded timestamp."""
    for video in videos:
        asset = rr.AssetVideo(path=video.path)
        rec.log(video.entity, asset, static=True)
        stamps = np.asarray(asset.read_frame_timestamps_nanos())
        rec.send_columns(
            video.entity,
            indexes=[rr.TimeColumn("video_time", duration=stamps.astype(np.float64) * 1e-9)],
            columns=rr.VideoFrameReference.columns_nanos(stamps),
        )
        rec.log(f"{video.entity}/outcome", rr.TextDocument(video.text), static=True)
