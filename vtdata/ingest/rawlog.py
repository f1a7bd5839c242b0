"""Raw multi-rate logs in MCAP: every stream at its own rate with its own timestamps.

Messages are JSON with Foxglove's schemas where one exists (``foxglove.CompressedImage`` for the
scene and tactile images, PNG, lossless; ``foxglove.PoseInFrame`` for the wrist; ``foxglove.Log``
for episode events), so a file opens in Foxglove; joint states, tactile wrenches and actions use
small ``vtdata.*`` JSON schemas. Chunks are small and flushed as they fill, so a crash leaves a
readable prefix (:func:`read_messages` returns what it holds and says where it stopped).
"""

from __future__ import annotations

import base64
import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vtdata.dataset.spec import encode_png
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VEC = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
SCHEMAS: dict[str, dict] = {
    "foxglove.CompressedImage": {
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"},
        },
    },
    "foxglove.PoseInFrame": {
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": {"type": "object", "properties": {"position": _VEC, "orientation": _QUAT}},
        },
    },
    "foxglove.Log": {
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "level": {"type": "integer"},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer"},
        },
    },
    "vtdata.JointState": {
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "name": {"type": "array", "items": {"type": "string"}},
            "position": {"type": "array", "items": {"type": "number"}},
        },
    },
    "vtdata.Text": {  # the demonstrator's phase per frame
        "type": "object",
        "properties": {"timestamp": _TIME, "text": {"type": "string"}},
    },
    "vtdata.Vector": {  # actions, tactile wrenches, hand state: named numbers
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "name": {"type": "array", "items": {"type": "string"}},
            "value": {"type": "array", "items": {"type": "number"}},
        },
    },
}
LOG_INFO = 2  # foxglove.Log levels: 1 debug, 2 info, 3 warning, 4 error
TOPICS = {
    "scene": "/scene/image",
    "wrist": "/robot/wrist_pose",
    "joints": "/robot/joint_state",
    "hand": "/robot/hand_state",
    "action": "/action",
    "objects": "/world/objects",
    "success": "/task/success",
    "events": "/events",
    "phase": "/demo/phase",
}


def tactile_topic(finger: str, kind: str) -> str:
    """``/tactile/<finger>/image`` or ``/tactile/<finger>/wrench``."""
    return f"/tactile/{finger}/{kind}"


class RawLogError(VtdataError):
    """A raw log that cannot be read or written; the message names the file (and topic, time)."""


def _stamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def stamp_seconds(stamp: dict[str, int]) -> float:
    return stamp["sec"] + stamp["nsec"] * 1e-9


def decode_image(message: dict) -> np.ndarray:
    """RGB ``uint8 (H, W, 3)`` of a ``foxglove.CompressedImage`` message (png or jpeg)."""
    import cv2

    raw = np.frombuffer(base64.b64decode(message["data"]), dtype=np.uint8)
    bgr = cv2.imdecode(raw, cv2.IMREAD_COLOR)
    if bgr is None:
        raise RawLogError(f"undecodable {message.get('format', '?')} image")
    return bgr[..., ::-1].copy()


class RawLogWriter:
    """Writes one episode's streams to an MCAP file.

    Args:
        path: The ``.mcap`` file (its folder is created).
        chunk_size: Bytes per chunk; smaller loses less on a crash [B].
    """

    def __init__(self, path: Path, chunk_size: int = 256 * 1024) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self._writer = Writer(self._file, chunk_size=chunk_size)
        self._writer.start(profile="", library="vtdata")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._last: dict[str, float] = {}

    def write(self, topic: str, schema: str, t: float, message: dict) -> None:
        """One message on ``topic`` stamped ``t`` [s] (log and publish time)."""
        if schema not in self._schemas:
            self._schemas[schema] = self._writer.register_schema(
                schema, "jsonschema", json.dumps(SCHEMAS[schema]).encode()
            )
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(topic, "json", self._schemas[schema])
        ns = round(t * 1e9)
        self._writer.add_message(self._channels[topic], ns, json.dumps(message).encode(), ns)

    def image(self, topic: str, t: float, image: np.ndarray, frame_id: str) -> None:
        self.write(
            topic,
            "foxglove.CompressedImage",
            t,
            {"timestamp": _stamp(t), "frame_id": frame_id, "data": encode_png(image, level=1), "format": "png"},
        )

    def pose(self, topic: str, t: float, pos: np.ndarray, quat_wxyz: np.ndarray, frame_id: str = "world") -> None:
        w, x, y, z = (float(v) for v in quat_wxyz)
        pose = {
            "position": dict(zip("xyz", map(float, pos), strict=True)),
            "orientation": {"x": x, "y": y, "z": z, "w": w},
        }
        self.write(topic, "foxglove.PoseInFrame", t, {"timestamp": _stamp(t), "frame_id": frame_id, "pose": pose})

    def vector(
        self,
        topic: str,
        t: float,
        names: Sequence[str],
        values: Sequence[float] | np.ndarray,
        schema: str = "vtdata.Vector",
    ) -> None:
        key = "position" if schema == "vtdata.JointState" else "value"
        self.write(topic, schema, t, {"timestamp": _stamp(t), "name": list(names), key: [float(v) for v in values]})

    def text(self, topic: str, t: float, text: str) -> None:
        self.write(topic, "vtdata.Text", t, {"timestamp": _stamp(t), "text": text})

    def metadata(self, name: str, values: dict[str, str]) -> None:
        """An MCAP metadata record (string keys and values)."""
        self._writer.add_metadata(name, values)

    def event(self, t: float, message: str, level: int = LOG_INFO) -> None:
        self.write(
            TOPICS["events"],
            "foxglove.Log",
            t,
            {"timestamp": _stamp(t), "level": level, "message": message, "name": "vtdata", "file": "", "line": 0},
        )

    def close(self) -> None:
        """Write the summary and close (a file never closed still reads up to its last whole chunk)."""
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()


@dataclass
class Message:
    topic: str
    schema: str
    time: float
    data: dict


def read_messages(path: Path, metadata: dict | None = None) -> tuple[list[Message], str | None]:
    """Every readable message in file order, and None or why reading stopped early (a truncated or
    corrupt file: the messages before the damage are returned). ``metadata``, when given, receives
    the file's metadata records by name."""
    from mcap.records import Channel, Metadata, Schema
    from mcap.records import Message as McapMessage
    from mcap.stream_reader import StreamReader

    path = Path(path)
    if not path.is_file():
        raise RawLogError(f"no raw log at {path}")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    out: list[Message] = []
    meta: dict[str, dict[str, str]] = {}
    stopped = None
    with open(path, "rb") as f:
        try:  # stream the records: works without the summary a crash did not write
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
                elif isinstance(record, Metadata):
                    meta[record.name] = dict(record.metadata)
                elif isinstance(record, McapMessage):
                    topic, schema = channels[record.channel_id]
                    out.append(Message(topic, schema, record.log_time * 1e-9, json.loads(record.data)))
        except Exception as exc:  # truncated chunk, bad CRC, not an MCAP at all
            last = f" (the last one read: {out[-1].topic} at {out[-1].time:.3f} s)" if out else ""
            stopped = f"{path}: unreadable after {len(out)} messages{last}: {type(exc).__name__}: {exc}"
            logger.warning("%s", stopped)
    if not out and stopped:
        raise RawLogError(stopped)
    if metadata is not None:
        metadata.update(meta)
    return out, stopped
