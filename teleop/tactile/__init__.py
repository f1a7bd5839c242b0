"""Vision-based tactile fingertip sensors (Digit-360-like), simulated from MuJoCo contacts."""

from teleop.tactile.config import TactileConfig
from teleop.tactile.sensor import TactileSensor

__all__ = ["TactileConfig", "TactileSensor"]
