"""Exploration around a demonstration: the success demonstrator with the wrist target wandering off its
path and back (an Ornstein-Uhlenbeck excursion), so recordings also show the states near the path that
a planner's candidates reach and demonstrations never do.
"""

from __future__ import annotations

import numpy as np

from teleop.action import Action
from teleop.demos.base import Demonstrator
from teleop.env import Frame

EXPLORE = "explore"  # the episode mode of such recordings


class Explorer:
    """Drives ``demo`` (its success mode) and adds the change of an excursion ``o_t`` to each wrist
    translation, so the wrist target is the demonstrator's plus ``o_t``: ``o`` follows
    ``do = -o / tau dt + std sqrt(2 dt / tau) dW``, stationary std ``std`` per axis, back to the path
    within about ``tau``. Phases and the end are the demonstrator's.

    Args:
        demo: The task's demonstrator (success mode).
        ctrl_dt: Control period [s].
        seed: Seed of the excursion.
        std: Stationary std of the excursion per axis [m].
        tau: Its correlation time [s].
    """

    def __init__(self, demo: Demonstrator, ctrl_dt: float, seed: int, std: float = 0.04, tau: float = 0.6) -> None:
        if std < 0 or tau <= 0 or ctrl_dt <= 0:
            raise ValueError(f"need std >= 0, tau > 0 and ctrl_dt > 0, got {std}, {tau} and {ctrl_dt}")
        self.demo = demo
        self.ctrl_dt, self.std, self.tau = ctrl_dt, std, tau
        self.rng = np.random.default_rng([seed, 1])
        self.offset = np.zeros(3)
        self.mode = EXPLORE

    @property
    def phase(self) -> str:
        return str(getattr(self.demo, "phase", ""))

    def reset(self, frame: Frame) -> None:
        self.demo.reset(frame)
        self.offset = np.zeros(3)

    def act(self, frame: Frame) -> Action | None:
        action = self.demo.act(frame)
        if action is None:
            return None
        dt = self.ctrl_dt
        kick = self.std * np.sqrt(2.0 * dt / self.tau) * self.rng.standard_normal(3)
        new = self.offset - self.offset * (dt / self.tau) + kick
        dpos = action.dpos + (new - self.offset)
        self.offset = new
        return Action(dpos=dpos, dquat=action.dquat, hand=action.hand)

    def close(self) -> None:
        self.demo.close()
