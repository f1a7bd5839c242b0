"""teleop: simulation and control of a Franka Panda + Allegro hand with four tactile fingertips.

Knows nothing about datasets or learning: it turns actions into physics and sensor frames.
"""

from teleop.action import Action
from teleop.env import EnvConfig, Frame, SimEnv
from teleop.errors import TeleopError

__all__ = ["Action", "EnvConfig", "Frame", "SimEnv", "TeleopError"]
