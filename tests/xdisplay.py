"""A virtual X display for GUI tests: Xvfb, typed keys (XTEST) and screenshots (python-xlib)."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from contextlib import contextmanager

import numpy as np


def available() -> str | None:
    """None when a virtual display can be started here, else why not."""
    if shutil.which("Xvfb") is None:
        return "Xvfb is not installed (Debian/Ubuntu: apt-get install xvfb)"
    try:
        import Xlib  # noqa: F401
    except ImportError:
        return "python-xlib is not installed (pip install -e '.[dev]')"
    return None


@contextmanager
def xvfb(width: int = 1280, height: int = 800):
    """Start Xvfb on a free display; yields its name (``:N``) and stops it afterwards."""
    read, write = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", f"{width}x{height}x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    try:
        with os.fdopen(read) as pipe:
            number = pipe.readline().strip()
        if not number:
            raise RuntimeError(f"Xvfb did not start (exit code {proc.poll()})")
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


class Screen:
    """Keys and pixels of an X display."""

    def __init__(self, name: str) -> None:
        from Xlib import display

        self.display = display.Display(name)
        self.root = self.display.screen().root

    def find_window(self, title_part: str, timeout: float = 60.0):
        """The first top-level window whose title contains ``title_part``, waiting for it to map."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for window in self.root.query_tree().children:
                name = window.get_wm_name() or ""
                if title_part in name and window.get_attributes().map_state:
                    return window
            time.sleep(0.2)
        raise TimeoutError(f"no window titled *{title_part}* within {timeout} s")

    def focus(self, window) -> None:
        """Move the pointer into ``window`` and give it the keyboard."""
        from Xlib import X
        from Xlib.ext import xtest

        geo = self.geometry(window)
        xtest.fake_input(self.display, X.MotionNotify, x=geo[0] + geo[2] // 2, y=geo[1] + geo[3] // 2)
        window.set_input_focus(X.RevertToParent, X.CurrentTime)
        self.display.sync()

    def geometry(self, window) -> tuple[int, int, int, int]:
        """(x, y, width, height) of ``window`` on the screen [px]."""
        geo = window.get_geometry()
        pos = window.translate_coords(self.root, 0, 0)
        return -pos.x, -pos.y, geo.width, geo.height

    def press(self, key: str, hold: float = 0.03, after: float = 0.08) -> None:
        """Type one key (an X keysym name: ``w``, ``Escape``, ``equal``), held ``hold`` s."""
        from Xlib import XK, X
        from Xlib.ext import xtest

        code = self.display.keysym_to_keycode(XK.string_to_keysym(key))
        if code == 0:
            raise ValueError(f"unknown keysym {key!r}")
        xtest.fake_input(self.display, X.KeyPress, code)
        self.display.sync()
        time.sleep(hold)
        xtest.fake_input(self.display, X.KeyRelease, code)
        self.display.sync()
        time.sleep(after)

    def grab(self, window=None) -> np.ndarray:
        """RGB pixels of ``window`` (or the whole screen), ``(H, W, 3)`` uint8."""
        from Xlib import X

        x, y, w, h = self.geometry(window) if window is not None else (0, 0, *self.geometry(self.root)[2:])
        raw = self.root.get_image(x, y, w, h, X.ZPixmap, 0xFFFFFFFF)
        bgrx = np.frombuffer(raw.data, np.uint8).reshape(h, w, 4)
        return np.ascontiguousarray(bgrx[:, :, 2::-1])
