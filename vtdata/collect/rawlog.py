"""Raw logs while recording: each episode's streams to ``DIR/raw/episode_NNNNNN.mcap`` at their own rates."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from teleop.action import ACTION_NAMES
from teleop.env import Frame
from vtdata.dataset import schema
from vtdata.dataset.spec import MCAP_EPISODE, MCAP_RECORDING, RecordingSpec
from vtdata.ingest.rawlog import TOPICS, RawLogWriter, tactile_topic


class EpisodeRawLog:
    """Streams one episode's frames to MCAP: the scene camera, wrist pose, joints, hand state and
    action per control step, every tactile sample (image and wrench) at its own time, and the
    frames' proprioception samples (``EnvConfig.proprio_rate``) in between.

    Args:
        path: The episode's ``.mcap``.
        fingers: Sensor names.
        spec: The recording spec, kept in the file's metadata so it converts on its own.
    """

    def __init__(self, path: Path, fingers: list[str], spec: RecordingSpec) -> None:
        self.writer = RawLogWriter(path)
        self.fingers = fingers
        self.spec = spec
        self.joint_names = list(schema.STATE_JOINTS)
        self.object_names = spec.features[schema.ENV_KEY]["names"]

    def start(self, task: str, mode: str, seed: int) -> None:
        self.writer.metadata(MCAP_RECORDING, self.spec.to_mcap_metadata())
        self.writer.metadata(MCAP_EPISODE, {"task": task, "mode": mode, "seed": str(seed)})
        self.writer.event(0.0, f"start task={task} mode={mode} seed={seed}")

    def log(self, frame: Frame, action: np.ndarray, phase: str = "") -> None:
        """One control step: the frame observed, the action then taken and the phase it belongs to."""
        w, t = self.writer, frame.time
        if frame.scene is not None:
            w.image(TOPICS["scene"], t, frame.scene, "scene_camera")
        for p in frame.proprio_samples:  # between frames, at EnvConfig.proprio_rate
            if abs(p.time - t) > 1e-9:  # the frame's own sample follows
                w.pose(TOPICS["wrist"], p.time, p.wrist_pos, p.wrist_quat)
                joints = np.concatenate([p.arm_q, p.hand_q])
                w.vector(TOPICS["joints"], p.time, self.joint_names, joints, "vtdata.JointState")
        w.pose(TOPICS["wrist"], t, frame.wrist_pos, frame.wrist_quat)
        w.vector(
            TOPICS["joints"], t, self.joint_names, np.concatenate([frame.arm_q, frame.hand_q]), "vtdata.JointState"
        )
        w.vector(TOPICS["hand"], t, ["hand.state"], [frame.hand_state])
        w.vector(TOPICS["action"], t, ACTION_NAMES, action)
        w.vector(TOPICS["objects"], t, self.object_names, frame.env_state)
        w.vector(TOPICS["success"], t, ["success"], [float(frame.success)])
        w.text(TOPICS["phase"], t, phase)
        names = schema.FORCE_COMPONENTS
        for sample in frame.tactile_samples:
            for k, finger in enumerate(self.fingers):
                if finger in sample.images:
                    w.image(tactile_topic(finger, "image"), sample.time, sample.images[finger], f"tactile_{finger}")
                w.vector(tactile_topic(finger, "wrench"), sample.time, names, sample.forces[3 * k : 3 * k + 3])

    def end(self, t: float, success: bool) -> None:
        self.writer.event(t, f"end success={success}")
        self.writer.close()

    def abort(self, t: float, why: str) -> None:
        self.writer.event(t, f"aborted: {why}", level=4)
        self.writer.close()
