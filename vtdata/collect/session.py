"""A teleoperation session: a person (or a key script) drives SimEnv; marked episodes go through the
same crash-safe recorder as ``vtdata record``.

Commands from the device: ``toggle_record`` starts an episode (from the current scene) or ends and
saves it, ``mark_success`` / ``mark_failure`` set its outcome (else the task's predicate at the end
decides), ``discard`` drops it, ``reset`` drops it and resets the scene from the next seed, ``quit``
saves an episode in progress and ends the session.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from teleop.devices.base import TwistDevice
from teleop.env import Frame, SimEnv
from vtdata.collect.record import episode_seed, frame_record
from vtdata.dataset.codecs import VIDEO_CODECS
from vtdata.dataset.reader import EpisodeRecord
from vtdata.dataset.recorder import Recorder
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)


DEVICES = ("keyboard", "spacemouse", "gamepad", "keyscript:FILE")


@dataclass
class TeleopConfig:
    """What ``vtdata teleop`` does.

    Attributes:
        task: Task registry name (see `vtdata tasks`).
        device: keyboard, spacemouse, gamepad or keyscript:FILE.
        out: Dataset folder.
        seed: Base seed (>= 0) of the scenes; a reset takes the next one.
        max_seconds: Longest session [simulated s].
        codec: Video codec: h264 (fast) or libsvtav1 (LeRobot's default).
    """

    task: str = "push"
    device: str = "keyboard"
    out: Path = Path("data/teleop")
    seed: int = 0
    max_seconds: float = 600.0
    codec: str = field(default="h264", metadata={"choices": VIDEO_CODECS})

    def __post_init__(self) -> None:
        from teleop.errors import InvalidName
        from teleop.tasks import names as task_names

        if self.task not in task_names():
            raise InvalidName("task", self.task, task_names())
        if self.device not in DEVICES[:-1] and not self.device.startswith("keyscript:"):
            raise VtdataError(f"Unknown device {self.device!r}. Available devices: {', '.join(DEVICES)}")
        if not (math.isfinite(self.max_seconds) and self.max_seconds > 0):
            raise VtdataError(f"--max-seconds must be a finite number > 0, got {self.max_seconds}")
        if self.seed < 0:
            raise VtdataError(f"--seed must be >= 0, got {self.seed}")
        self.out = Path(self.out)


@dataclass
class SessionState:
    """What the status overlay shows."""

    recording: bool = False
    episodes: int = 0
    mark: bool | None = None
    seed: int = 0
    frames: int = 0
    saved: list[EpisodeRecord] = field(default_factory=list)


def run_session(
    env: SimEnv,
    device: TwistDevice,
    recorder: Recorder,
    seed: int = 0,
    max_seconds: float = 600.0,
    realtime: bool = False,
    on_step: Callable[[Frame, SessionState], bool] | None = None,
) -> list[EpisodeRecord]:
    """Drive ``env`` from ``device`` until it quits (or ``max_seconds`` of simulated time).

    Args:
        realtime: Pace the loop to the control period (for a person at a viewer).
        on_step: Called after every step with the frame and the session state (a viewer's sync);
            returning False ends the session.
    """
    state = SessionState(seed=episode_seed(seed, 0))
    frame = env.reset(state.seed)
    device.reset(frame)
    resets = steps = 0
    instruction = env.task.instruction
    started = time.perf_counter()
    for _ in range(round(max_seconds / env.config.ctrl_dt)):
        steps += 1
        t0 = time.perf_counter()
        action = device.act(frame)
        for command in device.commands():
            if command == "toggle_record" and not state.recording:
                state.recording, state.mark, state.frames = True, None, 0
            elif command in ("toggle_record", "quit") and state.recording:
                _save(recorder, env, state, frame)
            elif command == "mark_success":
                state.mark = True
            elif command == "mark_failure":
                state.mark = False
            elif command in ("discard", "reset") and state.recording:
                recorder.discard_episode()
                state.recording = False
                logger.info("episode discarded")
            if command == "reset":
                resets += 1
                state.seed = episode_seed(seed, resets)
                frame = env.reset(state.seed)
                device.reset(frame)
        if action is None:
            break
        if state.recording:
            recorder.add_frame(frame_record(frame, action.to_array(), instruction, "teleop"))
            state.frames += 1
        frame = env.step(action)
        if on_step is not None and on_step(frame, state) is False:
            break
        if realtime:
            time.sleep(max(0.0, env.config.ctrl_dt - (time.perf_counter() - t0)))
    if state.recording:  # the session ended mid-episode: keep what was recorded
        _save(recorder, env, state, frame)
    wall = time.perf_counter() - started
    rate = steps * env.config.ctrl_dt / max(wall, 1e-9)
    logger.info("session: %d steps in %.1f s, %.2fx real time", steps, wall, rate)
    if realtime and rate < 0.9:
        logger.warning(
            "The session ran at %.2fx real time (simulation, rendering and the viewer share this machine's "
            "cores); the robot moved that much slower than the speeds say.",
            rate,
        )
    return state.saved


def _save(recorder: Recorder, env: SimEnv, state: SessionState, frame: Frame) -> None:
    state.recording = False
    if state.frames == 0:
        recorder.discard_episode()
        return
    success = frame.success if state.mark is None else state.mark
    mode = "teleop" if state.mark is None else ("teleop_success" if state.mark else "teleop_failure")
    info = recorder.save_episode(seed=state.seed, mode=mode, success=bool(success))
    state.saved.append(info)
    state.episodes += 1
    logger.info("saved episode %d (%s, success=%s)", info.index, mode, success)
