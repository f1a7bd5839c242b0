"""3Dconnexion SpaceMouse (6-DoF) through ``pyspacemouse`` 1.x or 2.x (``pip install 'vtdata[spacemouse]'``,
needs the hidapi library).

Push/pull/tilt/twist the cap to move and turn the wrist; the left button closes the hand while held,
the right button opens it; both together start/stop recording.
"""

from __future__ import annotations

import numpy as np

from teleop.devices.base import DeviceNotFound, TwistConfig, TwistDevice
from teleop.env import Frame


class SpaceMouseDevice(TwistDevice):
    """Reads the SpaceMouse state every step.

    Args:
        config: Speeds and control period.
        deadzone: Inputs below this magnitude count as zero (the cap never rests exactly at 0).
    """

    def __init__(self, config: TwistConfig | None = None, deadzone: float = 0.05) -> None:
        super().__init__(config)
        try:
            import pyspacemouse
        except ImportError as exc:
            raise DeviceNotFound(
                "The SpaceMouse needs pyspacemouse (and the hidapi library): pip install 'vtdata[spacemouse]'"
            ) from exc
        hint = "is it plugged in, and may this user read hidraw devices?"
        try:
            handle = pyspacemouse.open()
        except (RuntimeError, ValueError, OSError) as exc:  # pyspacemouse 2 raises when there is none
            raise DeviceNotFound(f"No SpaceMouse found ({exc}; {hint})") from exc
        if not handle:  # pyspacemouse 1 returns a false value
            raise DeviceNotFound(f"No SpaceMouse found ({hint})")
        # pyspacemouse 2 returns the device; 1 keeps it in the module (module-level read / close)
        self._device = handle if hasattr(handle, "read") and hasattr(handle, "close") else pyspacemouse
        self.deadzone = deadzone
        self._both = False

    def poll(self, frame: Frame) -> None:
        s = self._device.read()
        raw = np.array([s.y, -s.x, s.z, s.roll, s.pitch, -s.yaw], dtype=float)
        raw[np.abs(raw) < self.deadzone] = 0.0
        self.linear, self.angular = raw[:3], raw[3:]
        left, right = (bool(s.buttons[0]), bool(s.buttons[1])) if len(s.buttons) >= 2 else (False, False)
        if left and right and not self._both:
            self.command("toggle_record")
        self._both = left and right
        self.hand_rate = 0.0 if left == right else (1.0 if left else -1.0)

    def close(self) -> None:
        self._device.close()
