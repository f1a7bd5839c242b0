"""A gamepad through SDL2 (``pygame``; ``pip install 'vtdata[gamepad]'``).

Left stick: x/y; triggers: z down/up; right stick: pitch/yaw; bumpers: roll. A closes the hand while
held, B opens it; Start starts/stops recording, Back quits.
"""

from __future__ import annotations

import numpy as np

from teleop.devices.base import DeviceNotFound, TwistConfig, TwistDevice
from teleop.env import Frame

BUTTON_A, BUTTON_B, BUTTON_LB, BUTTON_RB, BUTTON_BACK, BUTTON_START = 0, 1, 4, 5, 6, 7


class GamepadDevice(TwistDevice):
    """Reads the first joystick SDL finds.

    Args:
        config: Speeds and control period.
        deadzone: Stick deflections below this count as zero.
    """

    def __init__(self, config: TwistConfig | None = None, deadzone: float = 0.1) -> None:
        super().__init__(config)
        try:
            import pygame
        except ImportError as exc:
            raise DeviceNotFound("The gamepad needs pygame (SDL2): pip install 'vtdata[gamepad]'") from exc
        pygame.joystick.init()
        pygame.display.init()
        if pygame.joystick.get_count() == 0:
            raise DeviceNotFound("No gamepad found by SDL (is it connected? try `python -m pygame.examples.joystick`)")
        self._pg = pygame
        self.pad = pygame.joystick.Joystick(0)
        self.pad.init()
        self.deadzone = deadzone
        self._pressed: set[int] = set()

    def poll(self, frame: Frame) -> None:
        pg, pad = self._pg, self.pad
        pg.event.pump()
        axis = [pad.get_axis(i) if i < pad.get_numaxes() else 0.0 for i in range(6)]
        lx, ly, lt, rx, ry, rt = axis  # SDL's usual layout
        twist = np.array([-ly, -lx, (rt - lt) / 2, 0.0, -ry, -rx])
        buttons = {b for b in range(pad.get_numbuttons()) if pad.get_button(b)}
        twist[3] = (BUTTON_RB in buttons) - (BUTTON_LB in buttons)
        twist[np.abs(twist) < self.deadzone] = 0.0
        self.linear, self.angular = twist[:3], twist[3:]
        self.hand_rate = (BUTTON_A in buttons) - (BUTTON_B in buttons)
        for button, name in ((BUTTON_START, "toggle_record"), (BUTTON_BACK, "quit")):
            if button in buttons and button not in self._pressed:
                self.command(name)
        self._pressed = buttons

    def close(self) -> None:
        self._pg.joystick.quit()
