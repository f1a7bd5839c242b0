"""Names of the robot's joints, fingers and sites: plain constants, importable without MuJoCo."""

from __future__ import annotations

HAND_PREFIX = "allegro/"
ARM_JOINTS: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring")
# Allegro's own names for the fingers (first, middle, ring finger; thumb).
FINGER_CODES: dict[str, str] = {"thumb": "th", "index": "ff", "middle": "mf", "ring": "rf"}
HAND_JOINTS: tuple[str, ...] = tuple(f"{HAND_PREFIX}{code}j{i}" for code in ("ff", "mf", "rf", "th") for i in range(4))
PALM_SITE = f"{HAND_PREFIX}palm_site"
