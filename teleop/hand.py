"""Allegro hand presets (open, closed) and the smooth motion between them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.errors import InvalidName

# Joint order: index (ff) 0-3, middle (mf) 0-3, ring (rf) 0-3, thumb (th) 0-3 [rad].
OPEN = np.array([0.0, 0.1, 0.1, 0.1] * 3 + [0.5, 0.2, 0.1, 0.1])
CLOSED = np.array([0.0, 1.45, 1.0, 0.9] * 3 + [1.3, 0.4, 0.9, 0.9])


# Pinch: thumb opposing index and middle, pads facing each other; found by optimizing forward
# kinematics for a 9 cm (open) and 1 cm (closed) gap between the pads, ring finger tucked.
PINCH_OPEN = np.array([0.0, 0.538, 0.966, -0.227] * 2 + [0.0, 0.3, 0.3, 0.3] + [1.396, 0.144, 0.497, -0.162])
PINCH_CLOSED = np.array([0.0, 1.61, 0.232, -0.227] * 2 + [0.0, 0.3, 0.3, 0.3] + [1.396, 0.283, 0.589, -0.162])
# The index and middle medial joints move in the first part of the command only: opening from a
# grip swings those fingers back about their base before they curl, so their medial links do not
# press down on the held object (which squeezes it out of the hand like a pip).
PINCH_SPAN = np.array([1.0, 1.0, 0.5, 1.0] * 2 + [1.0] * 8)


@dataclass(frozen=True)
class HandPreset:
    """Joint targets at command 0 (open) and 1 (closed) [rad], and per joint the fraction of the
    command range ``[0, span]`` over which it moves (1: all of it)."""

    open: np.ndarray
    closed: np.ndarray
    span: np.ndarray


PRESETS: dict[str, HandPreset] = {
    "power": HandPreset(OPEN, CLOSED, np.ones(16)),
    "pinch": HandPreset(PINCH_OPEN, PINCH_CLOSED, PINCH_SPAN),
}


class HandController:
    """Moves the hand state toward the commanded closure at a bounded rate.

    Args:
        close_time: Time for a full open-to-closed transition [s].
        lower: Lower joint limits of the 16 hand joints [rad].
        upper: Upper joint limits [rad].
        preset: ``power`` (open hand -> fist) or ``pinch`` (thumb against index and middle).
    """

    def __init__(self, close_time: float, lower: np.ndarray, upper: np.ndarray, preset: str = "power") -> None:
        if preset not in PRESETS:
            raise InvalidName("hand preset", preset, PRESETS)
        self.close_time = close_time
        self.preset = preset
        p = PRESETS[preset]
        self.open = np.clip(p.open, lower, upper)
        self.closed = np.clip(p.closed, lower, upper)
        self.span = p.span
        self.state = 0.0  # 0 open, 1 closed

    def reset(self, state: float = 0.0) -> None:
        self.state = float(np.clip(state, 0.0, 1.0))

    def step(self, command: float, dt: float) -> np.ndarray:
        """Advance toward ``command`` (0 open .. 1 closed) over ``dt`` [s]; return joint targets [rad]."""
        command = float(np.clip(command, 0.0, 1.0))
        max_change = dt / self.close_time
        self.state += float(np.clip(command - self.state, -max_change, max_change))
        return self.targets()

    def targets(self) -> np.ndarray:
        """Joint targets for the current state, with a smoothstep easing between the presets [rad]."""
        s = np.clip(self.state / self.span, 0.0, 1.0)
        eased = s * s * (3.0 - 2.0 * s)
        return self.open + eased * (self.closed - self.open)
