"""teleop: simulation and control of a Franka Panda + Allegro hand with four tactile fingertips.

Knows nothing about datasets or learning: it turns actions into physics and sensor frames. The names
below are imported on first use, so ``import teleop.names`` or ``teleop.env_config`` does not load
MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from teleop.action import Action
    from teleop.env import Frame, SimEnv
    from teleop.env_config import EnvConfig
    from teleop.errors import TeleopError

_LAZY = {
    "Action": "teleop.action",
    "EnvConfig": "teleop.env_config",
    "Frame": "teleop.env",
    "SimEnv": "teleop.env",
    "TeleopError": "teleop.errors",
}
__all__ = ["Action", "EnvConfig", "Frame", "SimEnv", "TeleopError"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'teleop' has no attribute {name!r}")
