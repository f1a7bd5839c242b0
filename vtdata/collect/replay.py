"""Replay a recorded episode: its stored actions from its seed, through the simulator again.

What a dataset stores is what was executed (``SimEnv.step`` runs float32 actions, as LeRobot stores
them), so a replay reproduces the episode frame for frame. :func:`replay` compares every replayed frame
with the recorded one (joint and wrist state, object poses, tactile wrenches, the task predicate), and
with ``out`` re-records it into a new dataset, for example with other camera or tactile settings.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from teleop.env_config import VISUALS
from vtdata.dataset import schema
from vtdata.dataset.codecs import VIDEO_CODECS
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError

if TYPE_CHECKING:
    from teleop.action import Action
    from teleop.env import Frame
    from teleop.env_config import EnvConfig
    from teleop.tasks import Task

logger = logging.getLogger(__name__)

COMPARED = (schema.STATE_KEY, schema.ENV_KEY, schema.FORCE_KEY)
EXIST = ("error", "resume")


@dataclass
class ReplayConfig:
    """What ``vtdata replay`` does.

    Attributes:
        dataset: Dataset folder.
        episode: Episode index to replay.
        tolerance: Largest absolute difference of a compared value that still counts as the same.
        out: Also record the replayed episode into this dataset (with the settings below).
        exist: error, or resume (append) when out already holds a dataset.
        camera_hw: Scene camera (height, width) of the re-recording [px] (default: as recorded).
        tactile_hw: Tactile image (height, width) of the re-recording [px] (default: as recorded).
        arm_visual: How the re-recording's camera shows the arm, hull or mesh (default: as recorded).
        hand_visual: How the re-recording's camera shows the hand, hull or mesh (default: as recorded).
        codec: Video codec of the re-recording.
    """

    dataset: Path = Path("data/push")
    episode: int = 0
    tolerance: float = 1e-5
    out: Path | None = None
    exist: str = field(default="error", metadata={"choices": EXIST})
    camera_hw: tuple[int, int] | None = None
    tactile_hw: tuple[int, int] | None = None
    arm_visual: str | None = field(default=None, metadata={"choices": VISUALS})
    hand_visual: str | None = field(default=None, metadata={"choices": VISUALS})
    codec: str = field(default="h264", metadata={"choices": VIDEO_CODECS})

    def __post_init__(self) -> None:
        self.dataset = Path(self.dataset)
        self.out = Path(self.out) if self.out is not None else None
        if self.episode < 0:
            raise VtdataError(f"--episode must be >= 0, got {self.episode}")
        if not self.tolerance >= 0:
            raise VtdataError(f"--tolerance must be >= 0, got {self.tolerance}")
        if self.exist not in EXIST:
            raise VtdataError(f"--exist must be one of {', '.join(EXIST)}, got {self.exist!r}")
        if self.codec not in VIDEO_CODECS:
            raise VtdataError(f"Unknown --codec {self.codec!r}. Available codecs: {', '.join(VIDEO_CODECS)}")
        for name in ("arm_visual", "hand_visual"):
            if getattr(self, name) not in (None, *VISUALS):
                flag = name.replace("_", "-")
                raise VtdataError(f"--{flag} must be one of {', '.join(VISUALS)}, got {getattr(self, name)!r}")
        for name in ("camera_hw", "tactile_hw"):
            value = getattr(self, name)
            if value is not None:
                if len(value) != 2 or min(int(v) for v in value) < 8:
                    raise VtdataError(f"--{name.replace('_', '-')} takes a height and a width >= 8 [px], got {value}")
                setattr(self, name, (int(value[0]), int(value[1])))
        rerender = (self.camera_hw, self.tactile_hw, self.arm_visual, self.hand_visual)
        if self.out is None and any(v is not None for v in rerender):
            raise VtdataError(
                "--camera-hw, --tactile-hw, --arm-visual and --hand-visual set a re-recording: give --out too"
            )
        if self.out is not None and self.out.resolve() == self.dataset.resolve():
            raise VtdataError(f"--out {self.out} is the replayed dataset itself: give another folder")


@dataclass
class ReplayReport:
    """How a replay compared with the recording.

    Attributes:
        episode: Episode index.
        seed: Its seed.
        frames: Frames compared.
        max_error: Per compared key, the largest absolute difference over the frames.
        first_divergence: The first frame where a key differs by more than the tolerance (None: none).
        recorded_success: The recorded outcome.
        replayed_success: The replay's outcome (the task predicate after the last action).
        out: The dataset the replay was recorded into, if any.
    """

    episode: int
    seed: int
    frames: int
    max_error: dict[str, float]
    first_divergence: int | None
    recorded_success: bool
    replayed_success: bool
    out: Path | None = None

    @property
    def reproduced(self) -> bool:
        return self.first_divergence is None and self.recorded_success == self.replayed_success


def recorded_task(ds: VtDataset) -> Task:
    """The dataset's task with the contact settings it was recorded under (a task's default may have
    changed since: rack_plate's cones did on 2026-12-24)."""
    from teleop.tasks import load

    task = load(ds.task)
    if ds.recording.contact is not None:
        task.config = dataclasses.replace(task.config, **ds.recording.contact)
    return task


def replay(config: ReplayConfig, progress: bool = True) -> ReplayReport:
    """Replay ``config.episode`` of ``config.dataset`` and compare it with the recording."""
    from teleop.env import SimEnv
    from vtdata.collect.record import recording_spec, run_episode
    from vtdata.dataset.recorder import Recorder

    ds = VtDataset(config.dataset)
    if config.episode >= ds.total_episodes:
        raise VtdataError(
            f"{ds.root} has {ds.total_episodes} episodes (0..{ds.total_episodes - 1}); no episode {config.episode}"
        )
    record = ds.record(config.episode)
    env_cfg = ds.env_config(render_camera=config.out is not None, render_tactile=config.out is not None)
    env_cfg = _resized(env_cfg, config)
    columns = ds.episode(config.episode, []).columns
    actions = np.stack(list(columns[schema.ACTION_KEY])).astype(np.float32)  # (T, 8) as stored
    recorded = {key: np.stack(list(columns[key])).reshape(len(actions), -1).astype(np.float64) for key in COMPARED}
    phases = [str(p) for p in columns[schema.PHASE_KEY]] if schema.PHASE_KEY in columns else None
    env = SimEnv(recorded_task(ds), env_cfg)
    recorder = None
    errors = dict.fromkeys(COMPARED, 0.0)
    first: list[int] = []  # the first frame that differs, once found
    bar = tqdm(total=len(actions), desc=f"replay episode {config.episode}", disable=not progress, leave=False)

    def compare(frame: Frame, _action: np.ndarray, _phase: str) -> None:
        values = _observed(frame)
        for key in COMPARED:
            err = float(
                np.max(np.abs(values[key].astype(np.float32).reshape(-1) - recorded[key][frame.index]), initial=0.0)
            )
            errors[key] = max(errors[key], err)
            if err > config.tolerance and not first:
                first.append(frame.index)
        bar.update(1)

    try:
        if config.out is not None:
            recorder = Recorder(config.out, recording_spec(env, config.codec), exist=config.exist)
        last = run_episode(env, StoredActions(actions, phases), record.seed, len(actions), recorder, compare)
        if recorder is not None:
            recorder.save_episode(seed=record.seed, mode=record.mode, success=last.success)
            recorder.close()
            recorder = None
    finally:
        bar.close()
        if recorder is not None:
            recorder.discard_episode()
            recorder.close()
        env.close()
    report = ReplayReport(
        episode=config.episode, seed=record.seed, frames=len(actions), max_error=errors,
        first_divergence=first[0] if first else None, recorded_success=record.success,
        replayed_success=bool(last.success), out=config.out,
    )  # fmt: skip
    if not report.reproduced:
        logger.warning(
            "episode %d did not replay as recorded: first difference at frame %s",
            config.episode,
            report.first_divergence,
        )
    return report


class StoredActions:
    """An action source that plays a recorded episode's actions back, each with its recorded phase
    (``replay`` where the dataset has none), so :func:`~vtdata.collect.record.run_episode` records a
    replay as it records a demonstration."""

    def __init__(self, actions: np.ndarray, phases: list[str] | None = None) -> None:
        if phases is not None and len(phases) != len(actions):
            raise VtdataError(f"{len(actions)} actions but {len(phases)} phases")
        self.actions = np.asarray(actions, dtype=np.float32)  # (T, 8)
        self.phases = phases
        self.t = 0
        self.phase = "replay"

    def reset(self, frame: Frame) -> None:
        self.t = 0
        self.phase = self._phase(0)

    def act(self, frame: Frame) -> Action | None:
        from teleop.action import Action

        if self.t >= len(self.actions):
            return None
        action = Action.from_array(self.actions[self.t])
        self.t += 1
        self.phase = self._phase(self.t)  # the phase of the next action, as run_episode reads it before act
        return action

    def _phase(self, t: int) -> str:
        return self.phases[t] if self.phases is not None and t < len(self.phases) else "replay"

    def close(self) -> None:
        pass


def _observed(frame: Frame) -> dict[str, np.ndarray]:
    return {
        schema.STATE_KEY: schema.frame_state(frame),
        schema.ENV_KEY: np.asarray(frame.env_state),
        schema.FORCE_KEY: np.asarray(frame.tactile_force),
    }


def _resized(env_cfg: EnvConfig, config: ReplayConfig) -> EnvConfig:
    changes: dict = {}
    if config.camera_hw is not None:
        changes.update(camera_height=int(config.camera_hw[0]), camera_width=int(config.camera_hw[1]))
    for name in ("arm_visual", "hand_visual"):
        if getattr(config, name) is not None:
            changes[name] = getattr(config, name)
    if config.tactile_hw is not None:
        changes["tactile"] = dataclasses.replace(
            env_cfg.tactile, height=int(config.tactile_hw[0]), width=int(config.tactile_hw[1])
        )
    return dataclasses.replace(env_cfg, **changes) if changes else env_cfg
