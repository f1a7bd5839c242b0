"""The 8-D action: wrist translation, wrist rotation and hand closure for one control step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.errors import InvalidAction

ACTION_NAMES: tuple[str, ...] = ("dx", "dy", "dz", "dqw", "dqx", "dqy", "dqz", "hand")
IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Action:
    """One control step's command.

    Attributes:
        dpos: Wrist translation in the world frame [m].
        dquat: Wrist rotation as a unit quaternion (w, x, y, z), applied in the world frame.
        hand: Hand closure command, 0 (open) .. 1 (closed).
    """

    dpos: np.ndarray
    dquat: np.ndarray
    hand: float

    @classmethod
    def from_array(cls, values: np.ndarray | list[float]) -> Action:
        """Validate an 8-vector ``[dx, dy, dz, dqw, dqx, dqy, dqz, hand]`` and build an action."""
        arr = np.asarray(values, dtype=np.float64)
        problems = []
        if arr.shape != (8,):
            raise InvalidAction(f"An action must have shape (8,) = {list(ACTION_NAMES)}, got shape {arr.shape}")
        bad = [ACTION_NAMES[i] for i in np.flatnonzero(~np.isfinite(arr))]
        if bad:
            problems.append(f"non-finite values in {bad}")
        norm = float(np.linalg.norm(arr[3:7])) if not bad else 1.0
        if norm < 1e-6:
            problems.append(
                "the delta quaternion [dqw, dqx, dqy, dqz] has zero norm (use [1, 0, 0, 0] for no rotation)"
            )
        if not bad and not -1e-6 <= arr[7] <= 1 + 1e-6:
            problems.append(f"hand = {arr[7]:.3f} is outside [0, 1] (0 open, 1 closed)")
        if problems:
            raise InvalidAction("Invalid action: " + "; ".join(problems))
        return cls(dpos=arr[:3].copy(), dquat=arr[3:7] / norm, hand=float(np.clip(arr[7], 0.0, 1.0)))

    @classmethod
    def hold(cls, hand: float) -> Action:
        """No wrist motion, the given hand command."""
        return cls(dpos=np.zeros(3), dquat=IDENTITY_QUAT.copy(), hand=hand)

    def to_array(self) -> np.ndarray:
        return np.concatenate([self.dpos, self.dquat, [self.hand]]).astype(np.float32)
