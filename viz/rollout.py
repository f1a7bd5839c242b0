"""Imagined (world-model) rollouts beside ground truth, on one timeline."""

from __future__ import annotations

import numpy as np
import rerun as rr


def log_rollout(
    predicted: np.ndarray, real: np.ndarray, fps: float, start_index: int = 0, entity: str = "rollout", recording=None
) -> None:
    """Log decoded predicted frames and the real ones side by side.

    Args:
        predicted: Imagined frames ``uint8 (T, H, W, 3)``.
        real: Real frames ``uint8 (T, H, W, 3)`` (same T).
        fps: Frame rate of the rollout [Hz] (6 for the world model).
        start_index: Frame index of the first predicted frame.
        entity: Entity path prefix.
    """
    predicted, real = np.asarray(predicted), np.asarray(real)
    if predicted.shape != real.shape or predicted.ndim != 4:
        raise ValueError(f"predicted {predicted.shape} and real {real.shape} must both be (T, H, W, 3)")
    for k in range(predicted.shape[0]):
        rr.set_time("frame_index", sequence=start_index + k, recording=recording)
        rr.set_time("timestamp", duration=(start_index + k) / fps, recording=recording)
        rr.log(f"{entity}/real", rr.Image(real[k]), recording=recording)
        rr.log(f"{entity}/predicted", rr.Image(predicted[k]), recording=recording)
        err = float(np.abs(predicted[k].astype(float) - real[k]).mean())
        rr.log(f"{entity}/error", rr.Scalars(err), recording=recording)
