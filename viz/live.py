"""Live view while recording: the same layout as ``vtdata view``, streamed frame by frame."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from viz.blueprint import episode_blueprint
from viz.episode import EpisodeLogger, StepData, log_episode_info


class LiveView:
    """Streams recorded frames to a spawned viewer (``sink=None``) or into an ``.rrd`` file.

    Args:
        fingers: Finger names in force-vector order.
        backgrounds: No-contact tactile image per finger.
        object_names: Task objects in ``env_state`` order.
        action_names: Names of the action entries.
        sink: ``None`` spawns the Rerun viewer; a path writes an ``.rrd`` file.
    """

    def __init__(
        self,
        fingers: Sequence[str],
        backgrounds: dict[str, np.ndarray],
        object_names: Sequence[str],
        action_names: Sequence[str],
        sink: Path | None = None,
    ) -> None:
        self.rec = rr.RecordingStream("vtdata", recording_id="vtdata-live")
        blueprint = episode_blueprint(fingers)
        if sink is None:
            self.rec.spawn(default_blueprint=blueprint)
        else:
            self.rec.save(sink, default_blueprint=blueprint)
        self._args = (list(fingers), backgrounds, list(object_names), list(action_names))
        self.logger: EpisodeLogger | None = None

    def start_episode(self, task: str, episode: int, mode: str) -> None:
        self.logger = EpisodeLogger(*self._args, recording=self.rec)
        rr.set_time("episode", sequence=episode, recording=self.rec)
        log_episode_info(task, episode, mode, None, self.rec)

    def log(self, step: StepData) -> None:
        if self.logger is None:
            raise RuntimeError("LiveView.log called before start_episode")
        self.logger.log(step)

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
