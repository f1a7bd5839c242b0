"""``vtdata view``: dataset episodes and raw logs shown in Rerun (viz, and so Rerun, is imported only
when something is shown)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError

if TYPE_CHECKING:
    from viz.episode import StepData


@dataclass
class Shown:
    """One episode as the Rerun layout shows it."""

    task: str
    index: int
    mode: str
    success: bool
    fingers: list[str]
    objects: list[str]
    backgrounds: dict[str, np.ndarray]
    steps: list[StepData]


def _steps(frames: list[dict], fingers: Sequence[str], timestamps: np.ndarray) -> list[StepData]:
    from viz.episode import StepData

    return [
        StepData(
            index=i,
            timestamp=float(timestamps[i]),
            scene=f[schema.SCENE_KEY],
            tactile={g: f[schema.tactile_key(g)] for g in fingers},
            state=np.asarray(f[schema.STATE_KEY], np.float32),
            forces=np.asarray(f[schema.FORCE_KEY], np.float32),
            env_state=np.asarray(f[schema.ENV_KEY], np.float32),
            action=np.asarray(f[schema.ACTION_KEY], np.float32),
            success=bool(np.asarray(f[schema.SUCCESS_KEY]).reshape(-1)[0]),
        )
        for i, f in enumerate(frames)
    ]


def dataset_episode(dataset: VtDataset, index: int) -> Shown:
    """One recorded episode, decoded."""
    episode = dataset.episode(index)
    fingers = dataset.fingers
    keys = [schema.SCENE_KEY, schema.STATE_KEY, schema.FORCE_KEY, schema.ENV_KEY, schema.ACTION_KEY, schema.SUCCESS_KEY]
    frames = [
        {
            **{k: (episode.videos[k][i] if k in episode.videos else episode.columns[k][i]) for k in keys},
            **{schema.tactile_key(g): episode.videos[schema.tactile_key(g)][i] for g in fingers},
        }
        for i in range(episode.length)
    ]
    record = episode.record
    steps = _steps(frames, fingers, np.asarray(episode.columns["timestamp"], np.float64))
    return Shown(record.task, index, record.mode, record.success, fingers, dataset.objects, dataset.backgrounds, steps)


def raw_episode(path: Path) -> Shown:
    """An MCAP raw log (``vtdata record --raw-log``) as a dataset episode, resampled onto the frame
    clock as ``vtdata convert`` would."""
    from vtdata.ingest.convert import episode_frames, log_recording
    from vtdata.ingest.rawlog import read_messages

    meta: dict = {}
    messages, _ = read_messages(path, meta)
    spec, episode = log_recording(Path(path), meta)
    frames, _ = episode_frames(Path(path), messages, spec, spec.fps)
    fingers = list(spec.info.fingers)
    steps = _steps(frames, fingers, np.arange(len(frames)) / spec.fps)
    success = bool(steps[-1].success) if steps else False
    return Shown(spec.info.task, 0, episode.get("mode", "unknown"), success, fingers, list(spec.info.objects), spec.backgrounds, steps)  # fmt: skip


def view_episodes(
    root: Path, episodes: Sequence[int], save: Path | None = None, web: bool = False, connect: str | None = None
) -> list[Path]:
    """Show episodes in Rerun (spawned viewer, web viewer, a running viewer, or ``.rrd`` files).
    ``root`` may also be one MCAP raw log (its one episode is shown).

    Returns:
        The ``.rrd`` files written (with ``save``; one per episode, suffixed when several).
    """
    from teleop.action import ACTION_NAMES
    from teleop.kinematics import RobotKinematics
    from viz.blueprint import episode_blueprint
    from viz.episode import EpisodeLogger, log_episode_info
    from viz.sinks import close_recording, open_recording, send_properties

    raw = Path(root).suffix == ".mcap"
    dataset = None if raw else VtDataset(root)
    if dataset is not None:
        for e in episodes:  # every index checked before the viewer starts
            dataset.check_episode(e)
    kinematics = RobotKinematics()
    written: list[Path] = []
    server = None
    for episode in [0] if raw else episodes:
        shown = raw_episode(Path(root)) if dataset is None else dataset_episode(dataset, episode)
        if not shown.steps:
            raise VtdataError(f"{root}: episode {episode} has no frames to show")
        path = None
        if save is not None:
            path = Path(save) if len(episodes) == 1 else Path(save).with_name(f"{Path(save).stem}_ep{episode}.rrd")
            written.append(path)
        rec, server = open_recording(
            f"{Path(root).name}-episode-{episode}",
            f"{Path(root).name} episode {episode}",
            episode_blueprint(shown.fingers),
            save=path,
            web=web,
            connect=connect,
            server=server,
        )
        send_properties(rec, "episode", index=episode, task=shown.task, mode=shown.mode, success=shown.success)
        log_episode_info(shown.task, episode, shown.mode, shown.success, rec)
        logger = EpisodeLogger(shown.fingers, shown.backgrounds, shown.objects, ACTION_NAMES, rec)
        for step in shown.steps:
            step.tip_pos, step.tip_rot = kinematics.fingertip_frames(step.state[8:15], step.state[15:31])
            logger.log(step)
        close_recording(rec, to_file=path is not None)
    return written
