"""MCAP raw logs -> a LeRobot dataset: every stream resampled onto the frame clock by timestamp.

Each file is one episode (``vtdata record --raw-log`` writes them; its metadata carries the
recording spec). A frame at time ``t`` takes each stream's latest sample at or before ``t`` within
the stream's tolerance (:mod:`vtdata.ingest.sync`); frames a stream misses are left out and
reported, never filled with stale data. Converting a recording's logs gives the dataset the direct
recording wrote. Nothing here imports the simulator.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vtdata.dataset import schema
from vtdata.dataset.codecs import VIDEO_CODECS
from vtdata.dataset.reader import EpisodeRecord
from vtdata.dataset.recorder import Recorder, spec_problems
from vtdata.dataset.spec import MCAP_EPISODE, MCAP_RECORDING, RecordingSpec
from vtdata.ingest.rawlog import TOPICS, Message, RawLogError, decode_image, read_messages, tactile_topic
from vtdata.ingest.sync import Stream, align, frame_clock, windows

logger = logging.getLogger(__name__)


@dataclass
class ConvertConfig:
    """What ``vtdata convert`` does.

    Attributes:
        files: The raw logs, one episode each, in episode order.
        out: Dataset folder.
        fps: Dataset frame rate [Hz] (the recorder's rate).
        tactile_window: Keep each frame's last K tactile samples per finger (the earlier ones as _prevJ cameras).
        codec: Video codec: h264 (default) or libsvtav1.
        exist: error, resume or overwrite when out is not empty.
    """

    files: list[Path] = field(default_factory=list)
    out: Path = Path("data/converted")
    fps: float = float(schema.FPS)
    tactile_window: int = 1
    codec: str = field(default="h264", metadata={"choices": VIDEO_CODECS})
    exist: str = "error"

    def __post_init__(self) -> None:
        if not self.files:
            raise RawLogError("no raw logs to convert")
        if self.tactile_window < 1:
            raise RawLogError(f"--tactile-window must be >= 1 sample, got {self.tactile_window}")
        if self.fps != schema.FPS:
            raise RawLogError(f"the dataset clock is {schema.FPS} Hz (the recorder's rate); got --fps {self.fps}")
        self.files = [Path(f) for f in self.files]
        self.out = Path(self.out)


@dataclass
class ConvertReport:
    """What a conversion did: the new episodes, and per file the frames left out for a missing stream."""

    episodes: list[EpisodeRecord] = field(default_factory=list)
    gaps: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    truncated: dict[str, str] = field(default_factory=dict)


MCAP_MAGIC = b"\x89MCAP0\r\n"


def check_log(path: Path) -> None:
    """Raise naming ``path`` unless it is a readable file that starts like an MCAP log."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise RawLogError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if head != MCAP_MAGIC:
        raise RawLogError(f"{path} is not an MCAP file (it does not start with the MCAP magic bytes)")


def log_recording(path: Path, meta: Mapping[str, dict[str, str]]) -> tuple[RecordingSpec, dict[str, str]]:
    """The recording spec and episode record (task, mode, seed) in a raw log's metadata."""
    if MCAP_RECORDING not in meta or MCAP_EPISODE not in meta:
        raise RawLogError(
            f"{path}: no {MCAP_RECORDING} / {MCAP_EPISODE} metadata (not written by `vtdata record --raw-log`)"
        )
    try:
        return RecordingSpec.from_mcap_metadata(meta[MCAP_RECORDING]), dict(meta[MCAP_EPISODE])
    except (KeyError, ValueError) as exc:
        raise RawLogError(f"{path}: damaged {MCAP_RECORDING} metadata ({type(exc).__name__}: {exc})") from None


def _by_topic(messages: list[Message]) -> dict[str, list[Message]]:
    out: dict[str, list[Message]] = {}
    for m in messages:
        out.setdefault(m.topic, []).append(m)
    return out


def episode_frames(
    path: Path, messages: list[Message], spec: RecordingSpec, fps: float, window: int = 1
) -> tuple[list[dict], dict]:
    """The dataset frames of one log, and the frame times each stream missed. With ``window`` K > 1,
    each frame also holds every finger's K - 1 earlier sensor samples (``..._prev1`` the latest of
    them); a frame without a full window is left out like any gap."""
    topics = _by_topic(messages)
    fingers = list(spec.info.fingers)
    needed = {
        "scene": TOPICS["scene"],
        "wrist": TOPICS["wrist"],
        "joints": TOPICS["joints"],
        "hand": TOPICS["hand"],
        "action": TOPICS["action"],
        "objects": TOPICS["objects"],
        "success": TOPICS["success"],
        **{f"image:{f}": tactile_topic(f, "image") for f in fingers},
        **{f"wrench:{f}": tactile_topic(f, "wrench") for f in fingers},
    }
    missing = [t for t in needed.values() if t not in topics]
    if missing:
        raise RawLogError(f"{path}: missing topic(s) {missing}; the log has {sorted(topics)}")
    scene_times = np.array([m.time for m in topics[TOPICS["scene"]]])
    clock = frame_clock(float(scene_times.min()), float(scene_times.max()), fps)
    streams = [Stream(key, np.array([m.time for m in topics[topic]])) for key, topic in needed.items()]
    # the simulator stamps frames on its physics grid, up to half a physics step off the ideal frame times
    lead = 0.5 * (spec.info.env.sim_dt if spec.info.env is not None else 0.0)
    result = align(clock, streams, lead=lead)
    if window > 1:
        for f in fingers:
            stream = next(s for s in streams if s.name == f"image:{f}")
            win = windows(stream, clock + lead, window, result.tolerance[stream.name])  # (F, K), oldest first
            for lag in range(1, window):
                result.index[f"image:{f}:prev{lag}"] = win[:, window - 1 - lag]
    phases = None  # logs of earlier releases have no phase topic
    if TOPICS["phase"] in topics:
        phase_stream = Stream("phase", np.array([m.time for m in topics[TOPICS["phase"]]]))
        picked = align(clock, [phase_stream], lead=lead).index["phase"]
        phases = [topics[TOPICS["phase"]][i].data["text"] if i >= 0 else "unknown" for i in picked]
    shape = tuple(spec.features[schema.SCENE_KEY]["shape"])

    def build(k: int) -> dict:  # the dataset frame of clock tick k
        pick = {key: topics[topic][result.index[key][k]].data for key, topic in needed.items()}
        scene = decode_image(pick["scene"])
        if scene.shape != shape:
            raise RawLogError(f"{TOPICS['scene']} at {clock[k]:.3f} s is {scene.shape}, the features say {shape}")
        pose = pick["wrist"]["pose"]
        p, q = pose["position"], pose["orientation"]
        joints = np.asarray(pick["joints"]["position"])
        tactile = {}
        for f in fingers:
            tactile[f] = decode_image(pick[f"image:{f}"])
            for lag in range(1, window):
                earlier = topics[needed[f"image:{f}"]][result.index[f"image:{f}:prev{lag}"][k]]
                tactile[schema.tactile_key(f, lag)] = decode_image(earlier.data)
        return schema.build_frame(
            scene=scene,
            tactile=tactile,
            state=schema.state_vector(
                np.array([p["x"], p["y"], p["z"]]),
                np.array([q["w"], q["x"], q["y"], q["z"]]),
                float(pick["hand"]["value"][0]),
                joints[:7],
                joints[7:],
            ),
            tactile_force=np.concatenate([pick[f"wrench:{f}"]["value"] for f in fingers]),
            env_state=np.asarray(pick["objects"]["value"]),
            action=np.asarray(pick["action"]["value"]),
            success=pick["success"]["value"][0] > 0.5,
            instruction=spec.info.instruction,
            phase=phases[k] if phases is not None else "unknown",
        )

    frames = []
    for k in np.flatnonzero(result.valid()):
        try:
            frames.append(build(int(k)))
        except (RawLogError, KeyError, IndexError, TypeError, ValueError) as exc:
            raise RawLogError(
                f"{path}: {exc}"
                if isinstance(exc, RawLogError)
                else f"{path}: the messages at {clock[k]:.3f} s are damaged ({type(exc).__name__}: {exc})"
            ) from None
    return frames, result.gaps()


def convert(config: ConvertConfig, progress: bool = True) -> ConvertReport:
    """Convert raw logs (one episode each, in the given order) into the dataset ``config.out``.

    A file that stops early (a crash while recording) converts as far as it reaches; a file that
    cannot be converted stops the run with an error naming it, leaving the episodes before it saved.
    """
    report = ConvertReport()
    for path in config.files:  # every file checked before the first is converted
        check_log(path)
    recorder: Recorder | None = None
    try:
        for path in tqdm(config.files, desc="convert", disable=not progress):
            meta: dict = {}
            messages, stopped = read_messages(path, meta)
            if stopped:
                report.truncated[str(path)] = stopped
            spec, episode = log_recording(path, meta)
            frames, gaps = episode_frames(path, messages, spec, config.fps, config.tactile_window)
            spec = spec.with_tactile_window(config.tactile_window)
            if gaps:
                report.gaps[str(path)] = gaps
                logger.warning(
                    "%s: frames left out for missing streams: %s", path, {k: len(v) for k, v in gaps.items()}
                )
            if not frames:
                raise RawLogError(f"{path}: no frame has every stream; nothing to convert")
            spec = dataclasses.replace(spec, info=dataclasses.replace(spec.info, codec=config.codec))
            if recorder is None:
                recorder = Recorder(config.out, spec, exist=config.exist)
            elif problems := spec_problems(recorder.spec, spec):
                raise RawLogError(f"{path} was recorded differently from the logs before it: " + "; ".join(problems))
            for frame in frames:
                recorder.add_frame(frame)
            ends = [
                m.data["message"]
                for m in messages
                if m.topic == TOPICS["events"] and "end success=" in m.data["message"]
            ]
            success = ends[-1].endswith("True") if ends else bool(frames[-1][schema.SUCCESS_KEY][0])
            report.episodes.append(
                recorder.save_episode(seed=int(episode["seed"]), mode=episode["mode"], success=success)
            )
    finally:
        if recorder is not None:
            recorder.close()
    return report
