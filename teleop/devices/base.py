"""What devices share with each other and with the scripted demonstrators.

A device is an action source (``reset`` / ``act(frame) -> Action | None`` / ``close``, as
:class:`teleop.demos.base.ActionSource`) that turns a person's input into a wrist twist and a hand
command, plus session commands (start/stop an episode, mark it, discard it, reset the scene) that
the recording session reads from :meth:`TwistDevice.commands`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.action import Action
from teleop.demos.base import axis_angle_quat
from teleop.env import Frame
from teleop.errors import TeleopError

COMMANDS = ("toggle_record", "mark_success", "mark_failure", "discard", "reset", "quit")


class DeviceError(TeleopError):
    """A device that cannot be used; the message says what is wrong and what to do."""


class DeviceNotFound(DeviceError):
    """A device whose driver or hardware is absent; the message names the extra to install."""


@dataclass
class TwistConfig:
    """How input maps to motion.

    Attributes:
        ctrl_dt: Control period [s].
        linear_speed: Wrist speed at full input [m/s].
        angular_speed: Wrist rotation speed at full input [rad/s].
        hand_speed: Hand closure rate at full input [1/s] (0 -> 1 in 1/hand_speed s).
        min_scale: Slowest speed scale.
        max_scale: Fastest speed scale.
    """

    ctrl_dt: float = 1.0 / 30.0
    linear_speed: float = 0.10
    angular_speed: float = 0.8
    hand_speed: float = 2.0
    min_scale: float = 0.125
    max_scale: float = 4.0

    def __post_init__(self) -> None:
        if self.ctrl_dt <= 0 or self.linear_speed <= 0 or self.angular_speed <= 0 or self.hand_speed <= 0:
            raise DeviceError("ctrl_dt, linear_speed, angular_speed and hand_speed must be > 0")
        if not 0 < self.min_scale <= 1.0 <= self.max_scale:
            raise DeviceError(f"need 0 < min_scale <= 1 <= max_scale, got {self.min_scale}, {self.max_scale}")


class TwistDevice:
    """Turns a normalized twist (each axis in [-1, 1]) and a hand rate into per-step actions.

    Subclasses set :attr:`linear`, :attr:`angular` and :attr:`hand_rate` from their input (or
    override :meth:`poll`), and queue session commands with :meth:`command`.
    """

    def __init__(self, config: TwistConfig | None = None) -> None:
        self.config = config or TwistConfig()
        self.linear: np.ndarray = np.zeros(3)  # world x, y, z in [-1, 1]
        self.angular: np.ndarray = np.zeros(3)  # roll, pitch, yaw in [-1, 1]
        self.hand_rate = 0.0  # -1 opening .. +1 closing
        self.hand = 0.0
        self.scale = 1.0
        self._commands: list[str] = []
        self.done = False

    def command(self, name: str) -> None:
        if name not in COMMANDS:
            raise DeviceError(f"Unknown command {name!r}. Available commands: {', '.join(COMMANDS)}")
        self._commands.append(name)
        if name == "quit":
            self.done = True

    def commands(self) -> list[str]:
        """Session commands since the last call, oldest first."""
        out, self._commands = self._commands, []
        return out

    def set_scale(self, factor: float) -> None:
        """Multiply the speed scale (clipped to the configured range)."""
        self.scale = float(np.clip(self.scale * factor, self.config.min_scale, self.config.max_scale))

    def poll(self, frame: Frame) -> None:
        """Read the device's input into linear / angular / hand_rate (a no-op here)."""

    def reset(self, frame: Frame) -> None:
        self.hand = float(frame.hand_state)
        self.linear[:], self.angular[:], self.hand_rate = 0.0, 0.0, 0.0

    def act(self, frame: Frame) -> Action | None:
        """This step's action from the current input; None once the person quits."""
        self.poll(frame)
        if self.done:
            return None
        cfg, dt = self.config, self.config.ctrl_dt
        lin = np.clip(self.linear, -1.0, 1.0) * cfg.linear_speed * self.scale * dt
        ang = np.clip(self.angular, -1.0, 1.0) * cfg.angular_speed * self.scale * dt
        self.hand = float(np.clip(self.hand + np.clip(self.hand_rate, -1, 1) * cfg.hand_speed * dt, 0.0, 1.0))
        return Action(dpos=lin, dquat=axis_angle_quat(ang), hand=self.hand)

    def close(self) -> None:
        """Release the hardware (nothing to release here)."""
