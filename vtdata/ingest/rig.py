"""Import real-rig recordings: ROS 2 (CDR) MCAP files -> a LeRobot dataset, through a mapping file.

The mapping (JSON) names the topics of a Franka + Allegro + Digit 360 rig::

    {
      "task": "push",                                   # task name stored with the episodes
      "instruction": "push the fruit to the target",
      "scene": "/camera/color/image_raw",               # sensor_msgs/Image or CompressedImage
      "tactile": {"thumb": "/digit/thumb/image", "index": "...", "middle": "...", "ring": "..."},
      "joints": ["/franka/joint_states", "/allegro/joint_states"],  # sensor_msgs/JointState
      "joint_names": {"panda_joint1": "joint1", ...},   # optional: rig name -> vtdata name
      "wrist": "/franka/ee_pose",                       # geometry_msgs/PoseStamped, world frame
      "objects": {"fruit": "/mocap/fruit"},             # optional PoseStamped per tracked object
      "hand_open": [16 floats], "hand_closed": [16 floats]  # optional: hand state = closure 0..1
    }

Conventions: stamps from each message's ``header.stamp``; images ``rgb8``, ``bgr8``, ``rgba8``,
``bgra8``, ``mono8`` or JPEG/PNG; quaternions stored wxyz. A rig has no 8-D command stream, so the
action of frame k is the wrist motion to frame k+1 (world-frame delta position and delta
quaternion) and the hand state of frame k+1; the last frame is dropped. Tactile wrenches are zeros
(the Digit 360 images carry the contact) and ``next.success`` is False unless a ``success`` topic
(std_msgs/Bool) is mapped.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vtdata.dataset import schema
from vtdata.dataset.codecs import VIDEO_CODECS
from vtdata.dataset.reader import EpisodeRecord
from vtdata.dataset.spec import RecordingInfo, RecordingSpec
from vtdata.ingest.rawlog import RawLogError
from vtdata.ingest.sync import Stream, align, frame_clock

logger = logging.getLogger(__name__)

JOINTS = list(schema.STATE_JOINTS)
ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")


@dataclass
class RigMapping:
    """Topics of a real rig (see the module docstring for the file format)."""

    task: str
    instruction: str
    scene: str
    tactile: dict[str, str]
    joints: list[str]
    wrist: str
    joint_names: dict[str, str] = field(default_factory=dict)
    objects: dict[str, str] = field(default_factory=dict)
    hand_open: list[float] | None = None
    hand_closed: list[float] | None = None
    success: str | None = None
    fps: float = schema.FPS

    @classmethod
    def load(cls, path: Path) -> RigMapping:
        path = Path(path)
        if not path.is_file():
            raise RawLogError(f"No rig mapping at {path}")
        try:
            values = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise RawLogError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(values, dict):
            raise RawLogError(f"{path}: a rig mapping is a JSON object of topic names, got {type(values).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        required = [
            f.name
            for f in dataclasses.fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        ]
        missing = [k for k in required if k not in values]
        if unknown or missing:
            raise RawLogError(
                f"{path}: " + "; ".join(
                    ([f"unknown key(s) {unknown}"] if unknown else []) + ([f"missing key(s) {missing}"] if missing else [])
                ) + f". Valid keys: {', '.join(sorted(names))}"
            )  # fmt: skip
        mapping = cls(**values)
        for side in ("hand_open", "hand_closed"):
            v = getattr(mapping, side)
            if v is not None and len(v) != len(schema.STATE_JOINTS) - 7:
                raise RawLogError(f"{path}: {side} needs {len(schema.STATE_JOINTS) - 7} values, got {len(v)}")
        return mapping


def ros_image(msg: Any, topic: str, t: float) -> np.ndarray:
    """RGB ``uint8 (H, W, 3)`` of a sensor_msgs/Image or CompressedImage."""
    import cv2

    if hasattr(msg, "format"):  # CompressedImage
        bgr = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise RawLogError(f"{topic} at {t:.3f} s: undecodable {msg.format} image")
        return bgr[..., ::-1].copy()
    enc = msg.encoding.lower()
    if enc not in ENCODINGS:
        raise RawLogError(f"{topic} at {t:.3f} s: image encoding {msg.encoding!r}; supported: {', '.join(ENCODINGS)}")
    channels = {"mono8": 1, "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}[enc]
    raw = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)[:, : msg.width * channels]
    img: np.ndarray = raw.reshape(msg.height, msg.width, channels)
    if enc == "mono8":
        return np.repeat(img, 3, axis=2)
    img = img[..., :3]
    return (img[..., ::-1] if enc.startswith("bgr") else img).copy()


def read_ros2(path: Path, topics: set[str]) -> dict[str, list[tuple[float, Any]]]:
    """``(header stamp [s], decoded message)`` per wanted topic of a ROS 2 MCAP file."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[float, Any]]] = {t: [] for t in topics}
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in reader.iter_decoded_messages(topics=sorted(topics)):
                header = getattr(decoded, "header", None)
                t = header.stamp.sec + header.stamp.nanosec * 1e-9 if header is not None else message.log_time * 1e-9
                out[channel.topic].append((t, decoded))
    except FileNotFoundError:
        raise RawLogError(f"no rig recording at {path}") from None
    except Exception as exc:  # truncated, corrupt, not ROS 2
        if not any(out.values()):
            raise RawLogError(f"{path}: not a readable ROS 2 MCAP ({type(exc).__name__}: {exc})") from exc
    missing = sorted(t for t, v in out.items() if not v)
    if missing:
        raise RawLogError(f"{path}: no messages on {missing}")
    return out


def _quat_wxyz(q: Any) -> np.ndarray:
    return np.array([q.w, q.x, q.y, q.z])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of two wxyz quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def rig_frames(path: Path, mapping: RigMapping) -> tuple[list[dict], dict, tuple[int, int], tuple[int, int]]:
    """The dataset frames of one rig recording, the gaps, and the scene / tactile image sizes."""
    wanted = {mapping.scene, mapping.wrist, *mapping.tactile.values(), *mapping.joints, *mapping.objects.values()}
    if mapping.success:
        wanted.add(mapping.success)
    msgs = read_ros2(path, wanted)
    scene_t = np.array([t for t, _ in msgs[mapping.scene]])
    clock = frame_clock(float(scene_t.min()), float(scene_t.max()), mapping.fps)
    streams = [Stream(topic, np.array([t for t, _ in msgs[topic]])) for topic in sorted(wanted)]
    result = align(clock, streams)
    valid = np.flatnonzero(result.valid())
    pick = {topic: [msgs[topic][i][1] if i >= 0 else None for i in result.index[topic]] for topic in wanted}
    rename = mapping.joint_names
    frames, poses, hands = [], [], []
    scene_hw = tactile_hw = (0, 0)
    for k in valid:
        t = float(clock[k])
        positions: dict[str, float] = {}
        for topic in mapping.joints:
            js = pick[topic][k]
            positions.update(
                {
                    rename.get(n, n).removeprefix("allegro/"): float(p)
                    for n, p in zip(js.name, js.position, strict=False)
                }
            )
        absent = [j for j in JOINTS if j not in positions]
        if absent:
            raise RawLogError(f"{path}: at {t:.3f} s the joint states lack {absent} (map names with joint_names)")
        q = np.array([positions[j] for j in JOINTS])
        hand = 0.0
        if mapping.hand_open is not None and mapping.hand_closed is not None:
            lo, hi = np.array(mapping.hand_open), np.array(mapping.hand_closed)
            hand = float(np.clip(np.mean((q[7:] - lo) / np.where(hi != lo, hi - lo, 1.0)), 0.0, 1.0))
        pose = pick[mapping.wrist][k].pose
        pos, quat = np.array([pose.position.x, pose.position.y, pose.position.z]), _quat_wxyz(pose.orientation)
        scene = ros_image(pick[mapping.scene][k], mapping.scene, t)
        tactile = {f: ros_image(pick[topic][k], topic, t) for f, topic in mapping.tactile.items()}
        shapes = {tuple(v.shape[:2]) for v in tactile.values()}
        if len(shapes) != 1 or (scene_hw != (0, 0) and scene.shape[:2] != scene_hw):
            raise RawLogError(
                f"{path}: image sizes change or differ at {t:.3f} s (scene {scene.shape[:2]}, tactile {shapes})"
            )
        scene_hw, tactile_hw = scene.shape[:2], next(iter(shapes))
        env = []
        for topic in mapping.objects.values():
            p = pick[topic][k].pose
            env += [p.position.x, p.position.y, p.position.z, *_quat_wxyz(p.orientation)]
        success = bool(pick[mapping.success][k].data) if mapping.success else False
        frame = schema.build_frame(
            scene=scene,
            tactile=tactile,
            state=schema.state_vector(pos, quat, hand, q[:7], q[7:]),
            tactile_force=np.zeros(3 * len(schema.FINGERS), np.float32),
            env_state=np.asarray(env, np.float32),
            action=np.zeros(8, np.float32),  # set below, from the next frame
            success=success,
            instruction=mapping.instruction,
            phase="rig",
        )
        frames.append(frame)
        poses.append((pos, quat))
        hands.append(hand)
    for k in range(len(frames) - 1):  # the action of frame k: the wrist motion to frame k+1
        (p0, q0), (p1, q1) = poses[k], poses[k + 1]
        dq = quat_multiply(q1, np.array([q0[0], -q0[1], -q0[2], -q0[3]]))  # world-frame delta: q1 = dq * q0
        frames[k][schema.ACTION_KEY] = np.concatenate([p1 - p0, dq, [hands[k + 1]]]).astype(np.float32)
    return frames[:-1], result.gaps(), scene_hw, tactile_hw


def rig_spec(mapping: RigMapping, scene_hw: tuple[int, int], tactile_hw: tuple[int, int], codec: str) -> RecordingSpec:
    """The recording spec of a rig import: its cameras, its sensors, its tracked objects."""
    fingers = list(mapping.tactile)
    features = schema.build_features(scene_hw, tactile_hw, schema.environment_names(list(mapping.objects)), fingers)
    info = RecordingInfo(
        task=mapping.task,
        instruction=mapping.instruction,
        objects=tuple(mapping.objects),
        fingers=tuple(fingers),
        source="rig",
        codec=codec,
        rig=dataclasses.asdict(mapping),
    )
    return RecordingSpec(info, features, fps=round(mapping.fps))


def import_rig(
    files: list[Path], mapping: RigMapping, out: Path, exist: str = "error", codec: str = "h264"
) -> list[EpisodeRecord]:
    """Convert rig recordings (one episode per file) into the dataset ``out``; returns the episodes' records."""
    from vtdata.dataset.recorder import Recorder

    if codec not in VIDEO_CODECS:
        raise RawLogError(f"Unknown codec {codec!r}. Available codecs: {', '.join(VIDEO_CODECS)}")
    recorder: Recorder | None = None
    infos: list[EpisodeRecord] = []
    try:
        for path in files:
            frames, gaps, scene_hw, tactile_hw = rig_frames(Path(path), mapping)
            if gaps:
                logger.warning(
                    "%s: frames left out for missing streams: %s", path, {k: len(v) for k, v in gaps.items()}
                )
            if not frames:
                raise RawLogError(f"{path}: no frame has every stream; nothing to import")
            if recorder is None:
                recorder = Recorder(out, rig_spec(mapping, scene_hw, tactile_hw, codec), exist=exist)
            for frame in frames:
                recorder.add_frame(frame)
            success = bool(frames[-1][schema.SUCCESS_KEY][0])
            infos.append(recorder.save_episode(seed=0, mode="rig", success=success))
    finally:
        if recorder is not None:
            recorder.close()
    return infos
