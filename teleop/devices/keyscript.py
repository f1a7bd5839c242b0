"""A key script: timed key events from a file, played into the keyboard device (headless sessions,
tests, demos).

Format: one event per line, ``TIME KEY [press|down|up]`` (TIME in simulated seconds since the
session's first reset; ``press`` is the default), blank lines and ``#`` comments ignored::

    0.0  B          # start recording
    0.1  W  down    # move +x ...
    0.6  W  up      # ... for half a second
    0.7  H          # close the hand
    1.5  B          # stop: the episode is saved
    1.6  ESCAPE
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from teleop.devices.base import DeviceError, TwistConfig
from teleop.devices.keyboard import COMMAND_KEYS, MOTION_KEYS, OTHER_KEYS, KeyboardDevice, valid_keys
from teleop.env import Frame

KINDS = ("press", "down", "up")


@dataclass(frozen=True)
class KeyEvent:
    time: float
    key: str
    kind: str = "press"


class KeyScript:
    """Timed key events, sorted by time."""

    def __init__(self, events: list[KeyEvent]) -> None:
        self.events = sorted(events, key=lambda e: e.time)

    @classmethod
    def parse(cls, text: str, source: str = "<script>") -> KeyScript:
        """Parse the script format; every bad line is reported at once with its number."""
        events, problems = [], []
        known = set(MOTION_KEYS) | set(COMMAND_KEYS) | set(OTHER_KEYS)
        for number, raw in enumerate(text.splitlines(), 1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.split()
            try:
                time = float(parts[0])
            except ValueError:
                problems.append(f"line {number}: time {parts[0]!r} is not a number")
                continue
            key = parts[1].upper() if len(parts) > 1 else ""
            kind = parts[2].lower() if len(parts) > 2 else "press"
            if key not in known:
                problems.append(f"line {number}: unknown key {key!r} (valid: {', '.join(valid_keys())})")
            elif kind not in KINDS or len(parts) > 3:
                problems.append(f"line {number}: expected 'TIME KEY [press|down|up]', got {line!r}")
            elif not math.isfinite(time) or time < 0:
                problems.append(f"line {number}: time {parts[0]!r} must be a finite number >= 0 [s]")
            else:
                events.append(KeyEvent(time, key, kind))
        if problems:
            raise DeviceError(f"Invalid key script {source}: " + "; ".join(problems))
        return cls(events)

    @classmethod
    def load(cls, path: Path) -> KeyScript:
        path = Path(path)
        if not path.is_file():
            raise DeviceError(f"No key script at {path}")
        return cls.parse(path.read_text(), str(path))

    @property
    def end(self) -> float:
        return self.events[-1].time if self.events else 0.0


class KeyScriptDevice(KeyboardDevice):
    """Plays a key script as if typed: events are applied at the first frame at or after their time;
    the session quits after the last event (plus the press hold time).

    Args:
        script: The events.
        config: Speeds and control period.
        hold: How long one press drives its axis [s].
    """

    def __init__(self, script: KeyScript, config: TwistConfig | None = None, hold: float = 0.2) -> None:
        super().__init__(config, hold)
        self.script = script
        self._next = 0
        self._elapsed = 0.0  # session time: scene resets do not restart the script

    def poll(self, frame: Frame) -> None:
        events = self.script.events
        while self._next < len(events) and events[self._next].time <= self._elapsed + 1e-9:
            e = events[self._next]
            {"press": self.press, "down": self.down, "up": self.up}[e.kind](e.key)
            self._next += 1
        if self._next >= len(events) and self._elapsed > self.script.end + self.hold_steps * self.config.ctrl_dt:
            self.done = True
        self._elapsed += self.config.ctrl_dt
        super().poll(frame)
