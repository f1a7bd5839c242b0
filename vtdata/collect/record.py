"""The recording job: a task's scripted demonstrator drives SimEnv, frames go to a Recorder."""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from teleop import demos
from teleop.demos.explore import EXPLORE
from teleop.env import EnvConfig, Frame, SimEnv
from teleop.errors import InvalidName
from teleop.tasks import names as task_names
from vtdata.collect import stop
from vtdata.collect.rawlog import EpisodeRawLog
from vtdata.dataset import schema
from vtdata.dataset.codecs import VIDEO_CODECS
from vtdata.dataset.reader import EpisodeRecord, raw_log_path
from vtdata.dataset.recorder import Recorder, check_output
from vtdata.dataset.spec import RecordingInfo, RecordingSpec
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)

EXIST = ("error", "resume", "overwrite")


@dataclass
class RecordConfig:
    """What ``vtdata record`` does.

    Attributes:
        task: Task registry name (see `vtdata tasks`).
        episodes: Number of episodes to add.
        out: Dataset folder.
        seed: Base seed (>= 0); episode i of the dataset is simulated from (seed, i).
        failure_rate: Fraction of the episodes run in one of the task's failure modes, 0..1 (round(F x N) of them).
        explore_rate: Fraction run in mode explore, 0..1 (of the others): the success demonstrator with the
            wrist target wandering off its path and back (about 4 cm), for states near the demonstrations.
        exist: error, resume or overwrite when out is not empty.
        max_seconds: Longest episode [s]; a demonstrator still running then is cut.
        codec: Video codec: h264 (fast) or libsvtav1 (LeRobot's default).
        raw_log: Also write each episode's streams, at their own rates, to out/raw/episode_NNNNNN.mcap.
        view: Stream the recording live to the Rerun viewer.
        workers: Processes simulating episodes at once (auto: one per core); the dataset is the same as with 1.
        pin_workers: With --workers N and at least N cores this process may use, worker k runs on the k-th
            of them only, its renderer's and encoder's threads too, as one process pinned to one core does
            (2 workers, 64 push episodes: 96.5 s against 99.2 s); --no-pin-workers lets the OS move them.
        ray: Record as Ray tasks on the cluster at this address (auto: the one this machine is in; local: a
            cluster started for the run); the output must be on storage every node sees.
        ray_batch: Episodes per Ray task (each task records one shard; a failed one is retried).
    """

    task: str = "push"
    episodes: int = 4
    out: Path = Path("data/push")
    seed: int = 0
    failure_rate: float = 0.25
    explore_rate: float = 0.0
    exist: str = field(default="error", metadata={"choices": EXIST})
    max_seconds: float = 12.0
    codec: str = field(default="h264", metadata={"choices": VIDEO_CODECS})
    raw_log: bool = False
    view: bool = False
    workers: int = field(default=1, metadata={"parse": lambda text: worker_count(text)})
    pin_workers: bool = True
    ray: str | None = None
    ray_batch: int = 4

    def __post_init__(self) -> None:
        if self.task not in task_names():
            raise InvalidName("task", self.task, task_names())
        if self.episodes < 1:
            raise VtdataError(f"--episodes must be >= 1, got {self.episodes}")
        if self.seed < 0:
            raise VtdataError(f"--seed must be >= 0, got {self.seed}")
        if not 0.0 <= self.failure_rate <= 1.0:
            raise VtdataError(f"--failure-rate must be in [0, 1], got {self.failure_rate}")
        if not 0.0 <= self.explore_rate <= 1.0:
            raise VtdataError(f"--explore-rate must be in [0, 1], got {self.explore_rate}")
        if not (math.isfinite(self.max_seconds) and self.max_seconds > 0):
            raise VtdataError(f"--max-seconds must be a finite number > 0, got {self.max_seconds}")
        if self.codec not in VIDEO_CODECS:
            raise VtdataError(f"Unknown --codec {self.codec!r}. Available codecs: {', '.join(VIDEO_CODECS)}")
        if self.exist not in EXIST:
            raise VtdataError(f"exist must be one of {', '.join(EXIST)}, got {self.exist!r}")
        if self.workers < 1:
            raise VtdataError(f"--workers must be >= 1 or auto, got {self.workers}")
        if (self.workers > 1 or self.ray) and self.view:
            raise VtdataError("--view shows one simulation; drop it, or drop --workers / --ray")
        if self.workers > 1 and self.ray:
            raise VtdataError("--workers and --ray both spread the episodes: give one of them")
        if self.ray_batch < 1:
            raise VtdataError(f"--ray-batch must be >= 1, got {self.ray_batch}")
        self.out = Path(self.out)


def worker_count(text: str) -> int:
    """``--workers``: a count, or ``auto`` for the cores this process may use."""
    import argparse

    if text == "auto":
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of processes or auto, got {text!r}") from None


def episode_seed(base_seed: int, episode_index: int) -> int:
    """Independent, reproducible seed of one episode."""
    return int(np.random.SeedSequence([base_seed, episode_index]).generate_state(1)[0])


def new_slots(base_seed: int, start: int, count: int, existing: Iterable[int]) -> list[int]:
    """The next ``count`` episode slots from ``start`` whose seed ``(base_seed, slot)`` is not already
    recorded (after a LeRobot edit deleted episodes, or a merge, slot ``i`` may be taken by a later
    episode; it is skipped, so no episode is simulated twice)."""
    taken = set(existing)
    slots: list[int] = []
    slot = start
    while len(slots) < count:
        if episode_seed(base_seed, slot) not in taken:
            slots.append(slot)
        slot += 1
    return slots


def assign_modes(
    n: int, failure_rate: float, failure_modes: tuple[str, ...], seed: int, explore_rate: float = 0.0
) -> list[str]:
    """round(F x n) failures, spread over the n episodes by ``seed``, cycling the failure modes; then
    round(E x n) of the others (as many as there are) in mode ``explore``."""
    n_fail = round(failure_rate * n) if failure_modes else 0
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    chosen = order[:n_fail]
    modes = ["success"] * n
    for k, idx in enumerate(sorted(chosen)):
        modes[idx] = failure_modes[k % len(failure_modes)]
    for idx in order[n_fail : n_fail + round(explore_rate * n)]:
        modes[idx] = EXPLORE
    return modes


def frame_record(frame: Frame, action: np.ndarray, instruction: str, phase: str) -> dict:
    """One LeRobot frame from an observed frame, the action taken in it and the phase it belongs to."""
    assert frame.scene is not None, "recording needs the scene camera (EnvConfig.render_camera)"
    return schema.build_frame(
        scene=frame.scene,
        tactile=frame.tactile,
        state=schema.frame_state(frame),
        tactile_force=frame.tactile_force,
        env_state=frame.env_state,
        action=action,
        success=frame.success,
        instruction=instruction,
        phase=phase,
    )


def recording_spec(env: SimEnv, codec: str = "h264") -> RecordingSpec:
    """The dataset features, recording description and tactile backgrounds of ``env``."""
    cfg = env.config
    features = schema.build_features(
        (cfg.camera_height, cfg.camera_width),
        (cfg.tactile.height, cfg.tactile.width),
        env.task.environment_names(),
        env.fingers,
    )
    info = RecordingInfo(
        task=env.task.name,
        instruction=env.task.instruction,
        objects=tuple(env.task.object_names),
        fingers=tuple(env.fingers),
        env=cfg,
        codec=codec,
        contact=env.task.contact_settings(),
    )
    return RecordingSpec(info, features, {s.tip.finger: s.background for s in env.sensors})


def run_episode(
    env: SimEnv,
    source: demos.ActionSource,
    seed: int,
    max_steps: int,
    recorder: Recorder | None,
    on_frame: Callable[[Frame, np.ndarray, str], None] | None = None,
) -> Frame:
    """Roll one episode from ``seed``; frames go to ``recorder`` (and ``on_frame``) when given, each
    with the source's phase at that frame (a demonstrator's, else ``teleop``).

    Returns:
        The last frame (observed after the last action; not recorded).
    """
    frame = env.reset(seed)
    source.reset(frame)
    for _ in range(max_steps):
        stop.check()  # a Ctrl-C the interpreter dropped (see vtdata.collect.stop)
        phase = getattr(source, "phase", "teleop")  # the segment the next action belongs to
        action = source.act(frame)
        if action is None:
            break
        if recorder is not None:
            recorder.add_frame(frame_record(frame, action.to_array(), env.task.instruction, phase))
        if on_frame is not None:
            on_frame(frame, action.to_array(), phase)
        frame = env.step(action)
    return frame


def live_view(env: SimEnv, sink: Path | None) -> tuple[Any, Callable[[Frame, np.ndarray, str], None]]:
    """A :class:`viz.live.LiveView` for ``env`` and the per-frame callback that feeds it."""
    from teleop.action import ACTION_NAMES
    from viz.episode import StepData
    from viz.live import LiveView

    backgrounds = {s.tip.finger: s.background for s in env.sensors}
    view = LiveView(env.fingers, backgrounds, env.task.object_names, ACTION_NAMES, sink)
    rots = env.data.site_xmat

    def on_frame(frame: Frame, action: np.ndarray, phase: str) -> None:
        step = StepData(
            frame.index,
            frame.time,
            frame.scene,
            frame.tactile,
            schema.frame_state(frame),
            frame.tactile_force,
            frame.env_state,
            action,
            frame.success,
            frame.fingertip_pos,
            np.stack([rots[s.site_id].reshape(3, 3) for s in env.sensors]),
        )
        view.log(step)

    return view, on_frame


def _both(
    a: Callable[[Frame, np.ndarray, str], None] | None, b: Callable[[Frame, np.ndarray, str], None] | None
) -> Callable[[Frame, np.ndarray, str], None] | None:
    if a is None or b is None:
        return a or b

    def call(frame: Frame, action: np.ndarray, phase: str) -> None:
        a(frame, action, phase)
        b(frame, action, phase)

    return call


def record(
    config: RecordConfig,
    env_config: EnvConfig | None = None,
    progress: bool = True,
    view_sink: Path | None = None,
) -> list[EpisodeRecord]:
    """Record ``config.episodes`` demonstrations into ``config.out``; return the new episodes' records.

    With ``config.workers`` > 1 the episodes are simulated in that many processes
    (:mod:`vtdata.collect.parallel`); the dataset holds the same episodes in the same order.

    Args:
        env_config: Simulation settings (default: :class:`~teleop.env.EnvConfig`'s).
        view_sink: ``.rrd`` file for the live view (``config.view``) instead of a spawned viewer.
    """
    env_config = env_config or EnvConfig()
    if env_config.proprio_rate and not config.raw_log:
        raise VtdataError("--proprio-rate only applies to raw logs; add --raw-log (or drop --proprio-rate)")
    from vtdata.collect.merge import finish_pending
    from vtdata.collect.parallel import record_parallel

    finish_pending(config.out, config.exist)  # what an interrupted `--workers` recording left
    check_output(config.out, config.exist)
    if config.ray:
        from vtdata.collect.distributed import record_ray

        return record_ray(config, env_config, progress)
    if config.workers > 1:
        return record_parallel(config, env_config, progress)
    env = SimEnv(config.task, env_config)
    spec = recording_spec(env, config.codec)
    recorder = Recorder(config.out, spec, exist=config.exist)
    jobs = plan_jobs(config, recorder)
    bar = tqdm(total=config.episodes, desc=f"record {config.task}", unit="ep", disable=not progress)
    show = config.view or view_sink is not None
    viewer, on_frame = live_view(env, view_sink) if show else (None, None)

    def saved(record_: EpisodeRecord) -> None:
        bar.set_postfix(mode=record_.mode, success=record_.success)
        bar.update(1)

    try:
        return record_jobs(env, recorder, spec, jobs, config, saved, viewer, on_frame)
    finally:
        bar.close()
        recorder.close()
        env.close()
        if viewer is not None:
            viewer.close()


def plan_jobs(config: RecordConfig, recorder: Recorder) -> list[tuple[int, str]]:
    """The ``(slot, mode)`` of each episode to add: the next slots whose seeds are not recorded yet,
    with round(F x N) failure modes spread over them by the seed."""
    start = recorder.num_episodes
    slots = new_slots(config.seed, start, config.episodes, [r.seed for r in recorder.infos])
    failure_modes = demos.modes(config.task)[1:]
    modes = assign_modes(config.episodes, config.failure_rate, failure_modes, config.seed + start, config.explore_rate)
    return list(zip(slots, modes, strict=True))


def record_jobs(
    env: SimEnv,
    recorder: Recorder,
    spec: RecordingSpec,
    jobs: Iterable[tuple[int, str]],
    config: RecordConfig,
    saved: Callable[[EpisodeRecord], None] | None = None,
    viewer: Any = None,
    on_frame: Callable[[Frame, np.ndarray, str], None] | None = None,
) -> list[EpisodeRecord]:
    """Simulate each ``(slot, mode)`` of ``jobs`` from seed ``(config.seed, slot)`` and save it into
    ``recorder`` (with its raw log under the recorder's folder when ``config.raw_log``); ``saved`` is
    called after each save. A crash mid-episode discards that episode only."""
    out = recorder.root
    max_steps = round(config.max_seconds / env.config.ctrl_dt)
    staging = out.with_name(out.name + ".raw-staging")
    for stale in staging.glob("*.mcap"):  # the log of an episode a crash cut short: never saved
        logger.warning("removing %s, the raw log of an episode that was not saved", stale)
        stale.unlink()
    new: list[EpisodeRecord] = []
    try:
        for slot, mode in jobs:
            stop.check()
            index = recorder.num_episodes
            seed = episode_seed(config.seed, slot)
            demo = demos.load(config.task, mode, env.config.ctrl_dt, seed=seed)
            if viewer is not None:
                viewer.start_episode(config.task, index, mode)
            final = raw_log_path(out, index)
            raw_path = staging / final.name  # moved into the dataset once the episode is saved
            raw = EpisodeRawLog(raw_path, env.fingers, spec) if config.raw_log else None
            callback = _both(on_frame, raw.log if raw is not None else None)
            if raw is not None:
                raw.start(config.task, mode, seed)
            try:
                last = run_episode(env, demo, seed, max_steps, recorder, callback)
            except BaseException as exc:
                recorder.discard_episode()
                if raw is not None:
                    raw.abort(float(env.data.time), type(exc).__name__)
                raise
            if raw is not None:
                raw.end(last.time, last.success)
            record_ = recorder.save_episode(seed=seed, mode=mode, success=last.success)
            if raw is not None:
                final.parent.mkdir(exist_ok=True)
                raw_path.replace(final)
            new.append(record_)
            if saved is not None:
                saved(record_)
    finally:
        if staging.is_dir() and not any(staging.iterdir()):
            staging.rmdir()
    return new
