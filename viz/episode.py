"""Log one dataset frame (or a live frame) to Rerun, in the layout of :mod:`viz.blueprint`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
import rerun as rr

FORCE_ARROW_SCALE = 0.01  # arrow length per newton [m/N]


@dataclass
class StepData:
    """Everything shown for one frame.

    Attributes:
        index: Frame index in the episode.
        timestamp: Time since the episode start [s].
        scene: Scene image ``uint8 (H, W, 3)``.
        tactile: Tactile image per finger.
        state: ``observation.state`` (wrist pos, wrist quat wxyz, hand state, joints).
        forces: ``observation.tactile_force`` (per finger normal, shear_x, shear_y) [N].
        env_state: ``observation.environment_state`` (position + wxyz quaternion per object).
        action: The 8-D action.
        success: The task predicate.
        tip_pos: Fingertip sensor positions ``(4, 3)`` [m], world frame.
        tip_rot: Fingertip sensor rotations ``(4, 3, 3)``.
    """

    index: int
    timestamp: float
    scene: np.ndarray | None
    tactile: dict[str, np.ndarray]
    state: np.ndarray
    forces: np.ndarray
    env_state: np.ndarray
    action: np.ndarray
    success: bool
    tip_pos: np.ndarray | None = None
    tip_rot: np.ndarray | None = None


@dataclass
class EpisodeLogger:
    """Logs the frames of one episode; keeps the wrist trajectory so far.

    Args:
        fingers: Finger names, in the order of the force vector.
        backgrounds: No-contact image per finger (for the contact maps).
        object_names: Names of the objects in ``env_state``.
        action_names: Names of the action entries.
        recording: Rerun recording (``None``: the global one).
    """

    fingers: Sequence[str]
    backgrounds: dict[str, np.ndarray]
    object_names: Sequence[str]
    action_names: Sequence[str]
    recording: rr.RecordingStream | None = None
    trajectory: list[np.ndarray] = field(default_factory=list)

    def log(self, step: StepData) -> None:
        rec = self.recording
        rr.set_time("frame_index", sequence=step.index, recording=rec)
        rr.set_time("timestamp", duration=step.timestamp, recording=rec)
        if step.scene is not None:
            rr.log("scene", rr.Image(step.scene), recording=rec)
        for finger, image in step.tactile.items():
            rr.log(f"tactile/{finger}/image", rr.Image(image), recording=rec)
            rr.log(
                f"tactile/{finger}/contact", rr.Image(contact_map(image, self.backgrounds.get(finger))), recording=rec
            )
        wrist, quat = step.state[:3], step.state[3:7]
        self.trajectory.append(np.asarray(wrist, dtype=np.float32))
        rr.log(
            "world/wrist",
            rr.Transform3D(translation=wrist, quaternion=rr.Quaternion(xyzw=[*quat[1:], quat[0]])),
            recording=rec,
        )
        rr.log("world/wrist_trajectory", rr.LineStrips3D([np.stack(self.trajectory)]), recording=rec)
        for k, name in enumerate(self.object_names):
            pose = step.env_state[7 * k : 7 * k + 7]
            rr.log(
                f"world/objects/{name}",
                rr.Transform3D(translation=pose[:3], quaternion=rr.Quaternion(xyzw=[*pose[4:7], pose[3]])),
                recording=rec,
            )
        forces = np.asarray(step.forces).reshape(-1, 3)
        if step.tip_pos is not None and step.tip_rot is not None:
            # force on the pad in the sensor frame: (shear_x, shear_y, -normal); drawn in the world frame
            local = np.stack([forces[:, 1], forces[:, 2], -forces[:, 0]], axis=1)
            vectors = np.einsum("kij,kj->ki", step.tip_rot, local) * FORCE_ARROW_SCALE
            rr.log("world/fingertips", rr.Points3D(step.tip_pos, radii=0.004), recording=rec)
            rr.log("world/fingertip_forces", rr.Arrows3D(origins=step.tip_pos, vectors=vectors), recording=rec)
        for name, value in zip(self.action_names, step.action, strict=True):
            rr.log(f"plots/action/{name}", rr.Scalars(float(value)), recording=rec)
        for finger, value in zip(self.fingers, forces[:, 0], strict=True):
            rr.log(f"plots/normal_force/{finger}", rr.Scalars(float(value)), recording=rec)
        rr.log("plots/state/hand", rr.Scalars(float(step.state[7])), recording=rec)
        rr.log("plots/state/success", rr.Scalars(float(step.success)), recording=rec)


def contact_map(image: np.ndarray, background: np.ndarray | None) -> np.ndarray:
    """Heat map of the difference from the no-contact image, ``uint8 (H, W, 3)`` RGB."""
    if background is None:
        background = np.median(image.reshape(-1, 3), axis=0)
    diff = np.abs(image.astype(np.int16) - background.astype(np.int16)).mean(axis=-1)
    scaled = np.clip(diff * 6.0, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(scaled, cv2.COLORMAP_INFERNO)[..., ::-1].copy()


def log_episode_info(task: str, episode: int, mode: str | None, success: bool | None, recording=None) -> None:
    """Episode outcome and task as a text log entry at its first frame."""
    rr.set_time("frame_index", sequence=0, recording=recording)
    rr.log(
        "log",
        rr.TextLog(f"episode {episode}: task {task!r}, mode {mode}, success {success}"),
        recording=recording,
    )
