"""What a recording is: its features, its configuration and its sensors' no-contact images, typed.

A :class:`RecordingSpec` is built once per recording and goes three ways:

- into LeRobot's ``meta/info.json``, inside the feature dicts (which LeRobot's own tools copy
  whole through ``delete_episodes``, ``split``, ``merge``, ``remove_feature``, ``recompute_stats``
  and ``reencode_videos``): the recording configuration under ``features["action"]["vtdata"]``
  (every LeRobot dataset keeps its actions) and each tactile sensor's no-contact image under its
  camera feature's ``"vtdata"`` key, as a base64 PNG (about 9 kB);
- into each raw MCAP log's metadata (:meth:`RecordingSpec.to_mcap_metadata`), so a log converts on
  its own;
- back out of either (:meth:`RecordingSpec.from_features`, :meth:`RecordingSpec.from_mcap_metadata`).
"""

from __future__ import annotations

import base64
import copy
import json
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from teleop.config import from_dict, to_dict
from teleop.env_config import EnvConfig
from teleop.errors import InvalidConfig
from vtdata.dataset import schema
from vtdata.errors import SchemaMismatch

META_KEY = "vtdata"  # the key of vtdata's metadata inside a LeRobot feature dict
LAYOUT = 2  # 1: the meta/vtdata/ sidecar of earlier releases; 2: metadata inside the features
SOURCES = ("sim", "rig")
MCAP_RECORDING = "vtdata.recording"  # MCAP metadata record: features, recording, backgrounds
MCAP_EPISODE = "vtdata.episode"  # MCAP metadata record: task, mode, seed


@dataclass(frozen=True)
class RecordingInfo:
    """How a dataset's episodes were recorded (compared whole before ``--resume`` appends).

    Attributes:
        task: Task registry name (for a rig import, the mapping's task name).
        instruction: The natural-language instruction (LeRobot's ``task`` string of every frame).
        objects: Task objects, in ``observation.environment_state`` order.
        fingers: Tactile sensors, in feature order.
        source: ``sim`` (recorded, teleoperated or converted from raw logs) or ``rig`` (a real rig).
        env: Simulation settings (``sim``; ``None`` for a rig).
        codec: Video codec of the camera streams.
        tactile_window: Tactile samples per finger kept in each frame (``convert --tactile-window``).
        rig: The rig's topic mapping (``rig``).
        contact: The task's contact settings the physics ran with (``sim``): ``friction_cone`` and
            ``impratio`` (:class:`teleop.tasks.base.TaskConfig`); a simulated recording without them (one
            stored before they were kept) was recorded under the Menagerie Panda's (:data:`CONTACT_BEFORE`).
    """

    task: str
    instruction: str
    objects: tuple[str, ...]
    fingers: tuple[str, ...]
    source: str = "sim"
    env: EnvConfig | None = None
    codec: str = "h264"
    tactile_window: int = 1
    rig: dict[str, Any] | None = None
    contact: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise SchemaMismatch(f"Unknown recording source {self.source!r}. Valid: {', '.join(SOURCES)}")
        if self.source == "sim" and self.env is None:
            raise SchemaMismatch("a simulated recording needs its EnvConfig (env)")
        if self.tactile_window < 1:
            raise SchemaMismatch(f"tactile_window must be >= 1, got {self.tactile_window}")
        if self.source == "sim" and self.contact is None:  # stored before recordings kept them
            object.__setattr__(self, "contact", dict(CONTACT_BEFORE))

    def to_dict(self) -> dict[str, Any]:
        out = to_dict(self)
        if self.env is not None:  # a machine's model folder is not part of how the data were made
            out["env"]["menagerie_root"] = None
        return out

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> RecordingInfo:
        values = dict(values)
        if isinstance(values.get("env"), Mapping):
            values["env"] = recorded_env(values["env"])
        try:
            return from_dict(cls, values)
        except (InvalidConfig, TypeError) as exc:
            raise SchemaMismatch(f"invalid vtdata recording description: {exc}") from None

    def differences(self, other: RecordingInfo) -> list[str]:
        """``name: this -> other`` for every setting that differs (nested settings by dotted name)."""
        return _diff(self.to_dict(), other.to_dict(), "")


# Simulation settings added after datasets had been recorded without them, with the value those
# datasets were made with (a missing setting must not read as today's default).
RECORDED_BEFORE: dict[str, Any] = {"hand_visual": "mesh"}
# The contact settings of every task before tasks had them: the Menagerie Panda's (pyramidal cones, impratio 10).
CONTACT_BEFORE: dict[str, Any] = {"friction_cone": "pyramidal", "impratio": 10.0}


def recorded_env(values: Mapping[str, Any]) -> dict[str, Any]:
    """A stored ``EnvConfig`` dict with the settings it predates filled in as it was recorded."""
    return {**RECORDED_BEFORE, **values}


def _diff(a: Any, b: Any, path: str) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b), key=str):
            out += _diff(a.get(key), b.get(key), f"{path}.{key}" if path else str(key))
        return out
    return [] if a == b else [f"{path}: {a!r} -> {b!r}"]


def encode_png(image: np.ndarray, level: int = 9) -> str:
    """Base64 PNG of an RGB ``uint8 (H, W, 3)`` image (lossless; ``level`` 0..9 trades size for time)."""
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, level])
    if not ok:
        raise SchemaMismatch(f"could not PNG-encode an image of shape {image.shape}")
    return base64.b64encode(buf.tobytes()).decode("ascii")


def decode_png(text: str | bytes) -> np.ndarray:
    """RGB ``uint8 (H, W, 3)`` of a PNG (base64 text, or raw bytes)."""
    import cv2

    raw = base64.b64decode(text) if isinstance(text, str) else text
    bgr = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise SchemaMismatch("an undecodable PNG in the vtdata metadata")
    return bgr[..., ::-1].copy()


@dataclass
class RecordingSpec:
    """A recording's LeRobot features, configuration and tactile backgrounds.

    Attributes:
        info: How the episodes were recorded.
        features: LeRobot feature spec (from :func:`vtdata.dataset.schema.build_features`), without
            vtdata's metadata (see :meth:`lerobot_features`).
        backgrounds: Each sensor's no-contact image ``uint8 (H, W, 3)`` by finger (empty for a rig).
        fps: Frame rate [Hz].
        robot_type: LeRobot's ``robot_type``.
    """

    info: RecordingInfo
    features: dict[str, dict]
    backgrounds: dict[str, np.ndarray] = field(default_factory=dict)
    fps: int = schema.FPS
    robot_type: str = schema.ROBOT_TYPE

    def lerobot_features(self) -> dict[str, dict]:
        """``features`` with the recording configuration and backgrounds embedded (``meta/info.json``)."""
        out = copy.deepcopy(self.features)
        out[schema.ACTION_KEY][META_KEY] = {"layout": LAYOUT, "recording": self.info.to_dict()}
        for finger, image in self.backgrounds.items():
            key = schema.tactile_key(finger)
            if key in out:
                out[key][META_KEY] = {"finger": finger, "background_png": encode_png(image)}
        return out

    @classmethod
    def from_features(cls, features: Mapping[str, dict], fps: int, robot_type: str | None) -> RecordingSpec | None:
        """The spec embedded in a dataset's features, or None when they carry none."""
        action = features.get(schema.ACTION_KEY, {})
        meta = action.get(META_KEY) if isinstance(action, dict) else None
        if not isinstance(meta, dict) or "recording" not in meta:
            return None
        info = RecordingInfo.from_dict(meta["recording"])
        plain: dict[str, dict] = {}
        backgrounds: dict[str, np.ndarray] = {}
        for key, ft in features.items():
            if key in schema.LEROBOT_DEFAULT_FEATURES:
                continue
            plain[key] = {k: v for k, v in ft.items() if k not in (META_KEY, "info")}
            extra = ft.get(META_KEY)
            if isinstance(extra, dict) and "background_png" in extra:
                backgrounds[str(extra["finger"])] = decode_png(extra["background_png"])
        return cls(info, plain, backgrounds, int(fps), robot_type or schema.ROBOT_TYPE)

    def with_tactile_window(self, window: int) -> RecordingSpec:
        """This spec with every finger's ``window - 1`` earlier samples per frame as extra cameras."""
        features = dict(self.features)
        for finger in self.info.fingers:
            for lag in range(1, window):
                features[schema.tactile_key(finger, lag)] = dict(self.features[schema.tactile_key(finger)])
        return replace(self, features=features, info=replace(self.info, tactile_window=window))

    def to_mcap_metadata(self) -> dict[str, str]:
        """The MCAP metadata record (string values) that lets a raw log convert on its own."""
        features = {k: {**v, "shape": list(v["shape"])} for k, v in self.features.items()}
        return {
            "layout": str(LAYOUT),
            "features": json.dumps(features),
            "recording": json.dumps(self.info.to_dict()),
            "backgrounds": json.dumps({f: encode_png(img) for f, img in self.backgrounds.items()}),
            "fps": str(self.fps),
            "robot_type": self.robot_type,
        }

    @classmethod
    def from_mcap_metadata(cls, record: Mapping[str, str]) -> RecordingSpec:
        """Inverse of :meth:`to_mcap_metadata` (logs of earlier releases too)."""
        features = json.loads(record["features"])
        for ft in features.values():
            ft["shape"] = tuple(ft["shape"])
        if "recording" not in record:  # an earlier release: recording info + sidecar files
            from vtdata.dataset.legacy import legacy_recording

            sidecar = {k: base64.b64decode(v) for k, v in json.loads(record["sidecar"]).items()}
            info, backgrounds = legacy_recording(json.loads(record["info"]), sidecar, features)
            extra = {schema.PHASE_KEY: schema.phase_feature(), **schema.episode_features()}
            return cls(info, {**features, **extra}, backgrounds)
        backgrounds = {f: decode_png(v) for f, v in json.loads(record["backgrounds"]).items()}
        info = RecordingInfo.from_dict(json.loads(record["recording"]))
        fps, robot_type = int(record.get("fps", schema.FPS)), record.get("robot_type") or schema.ROBOT_TYPE
        return cls(info, features, backgrounds, fps, robot_type)
