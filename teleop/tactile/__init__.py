"""Vision-based tactile fingertip sensors (Digit-360-like), simulated from MuJoCo contacts.

``TactileSensor`` (which needs MuJoCo) is imported on first use; ``TactileConfig`` is a plain dataclass.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from teleop.tactile.config import TactileConfig

if TYPE_CHECKING:
    from teleop.tactile.sensor import TactileSensor

__all__ = ["TactileConfig", "TactileSensor"]


def __getattr__(name: str) -> Any:
    if name == "TactileSensor":
        from teleop.tactile.sensor import TactileSensor

        return TactileSensor
    raise AttributeError(f"module 'teleop.tactile' has no attribute {name!r}")
