"""When the tactile sensors sample, independently of the physics and control rates."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TactileSample:
    """One reading of all four sensors.

    Attributes:
        time: Simulated time since reset [s].
        images: Tactile image per finger ``uint8 (H, W, 3)`` (empty when images are not rendered).
        forces: Per finger (normal, shear_x, shear_y) in finger order [N], ``(12,)``.
    """

    time: float
    images: dict[str, np.ndarray]
    forces: np.ndarray


def sample_steps(control_step: int, ctrl_dt: float, sim_dt: float, rate_hz: float) -> list[int]:
    """Physics-step indices (since reset) at which the sensors sample during one control step.

    Sample ``j`` is due at ``j / rate_hz`` seconds and taken after the physics step nearest that time
    (the same rounding that places control steps, so at 30 and 60 Hz samples land on frame times).
    Control step ``k`` covers physics steps ``(start, end]``.

    Args:
        control_step: Index k of the control step.
        ctrl_dt: Control period [s].
        sim_dt: Physics step [s].
        rate_hz: Sensor rate [Hz].
    """
    start = round(control_step * ctrl_dt / sim_dt)
    end = round((control_step + 1) * ctrl_dt / sim_dt)
    steps = []
    j = max(math.floor(start * sim_dt * rate_hz) - 1, 0)
    while True:
        step = round(j / rate_hz / sim_dt)
        if step > end:
            break
        if step > start:
            steps.append(step)
        j += 1
    return steps
