"""`vtdata teleop --device keyboard` in a real MuJoCo viewer window, on a virtual X display.

Keys are typed into the window through XTEST, so they travel the whole way a person's do: X server ->
GLFW -> the viewer's key callback -> the device -> the recorded actions. Run with ``pytest -m gui``
(needs Xvfb and python-xlib). With ``VTDATA_SCREENSHOT=FILE.png`` the window's screenshot is kept
(the README's picture comes from it).
"""

from __future__ import annotations

import os
import threading
import time

import cv2
import numpy as np
import pytest
import xdisplay

from teleop.devices.base import TwistConfig
from vtdata.cli import main as cli_main
from vtdata.collect.viewer import TeleopViewer
from vtdata.dataset import VtDataset, schema

pytestmark = pytest.mark.gui


@pytest.fixture()
def display(monkeypatch):
    why = xdisplay.available()
    if why is not None:
        pytest.skip(why)
    import glfw

    with xdisplay.xvfb() as name:
        monkeypatch.setenv("DISPLAY", name)
        yield xdisplay.Screen(name)
        glfw.terminate()  # let go of the display before it stops


class Watch:
    """What the session shows the person: the latest frame and session state, per step."""

    def __init__(self) -> None:
        self.viewer: TeleopViewer | None = None
        self.steps = 0
        self.frame = self.state = None

    def wait(self, condition, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError("the session did not get there")
            time.sleep(0.02)

    def hold(self, screen: xdisplay.Screen, key: str, steps: int) -> None:
        """Keep ``key`` going for ``steps`` control steps (a press drives 6; the viewer sees presses)."""
        start = self.steps
        while self.steps < start + steps:
            mark = self.steps
            screen.press(key, after=0.0)
            self.wait(lambda mark=mark: self.steps >= min(mark + 3, start + steps))


def test_a_person_at_the_viewer_records_what_they_typed(display, tmp_path, monkeypatch):
    watch = Watch()
    init, on_step = TeleopViewer.__init__, TeleopViewer.on_step

    def keep(self, *args, **kwargs):
        init(self, *args, **kwargs)
        watch.viewer = self

    def step(self, frame, state):
        watch.frame, watch.state = frame, state
        watch.steps += 1
        return on_step(self, frame, state)

    monkeypatch.setattr(TeleopViewer, "__init__", keep)
    monkeypatch.setattr(TeleopViewer, "on_step", step)
    seen: dict = {}
    errors: list[BaseException] = []

    def person() -> None:
        try:
            window = display.find_window("MuJoCo")
            watch.wait(lambda: watch.steps > 10)  # the viewer is drawing
            handle = watch.viewer.handle
            display.focus(window)
            seen["flags"] = (np.array(handle.opt.flags), np.array(handle.user_scn.flags))
            display.press("b")  # start recording
            watch.wait(lambda: watch.state.recording and watch.state.frames >= 3)
            watch.hold(display, "w", 20)  # +x
            watch.hold(display, "r", 9)  # +z
            display.press("h")  # close the hand
            watch.wait(lambda: watch.frame.hand_state > 0.99)
            mark = watch.steps
            watch.wait(lambda: watch.steps >= mark + 8)
            seen["live"] = display.grab(window)  # the fingertips touching (the README's picture)
            watch.wait(lambda: watch.steps >= mark + 30)  # the arm and the fingers come to rest
            first = watch.state.frames  # the recorded frame shown now (give or take one)
            seen["shot"] = display.grab(window)
            seen["shown"] = range(max(0, first - 5), watch.state.frames + 2)  # the window draws a bit behind
            seen["after"] = (np.array(handle.opt.flags), np.array(handle.user_scn.flags))
            display.press("y")  # mark success
            watch.wait(lambda: watch.state.mark)
            display.press("b")  # stop and save
            watch.wait(lambda: watch.state.episodes == 1)
            display.press("Escape")
        except BaseException as exc:
            errors.append(exc)
            display.press("Escape")

    thread = threading.Thread(target=person, daemon=True)
    thread.start()
    out = tmp_path / "teleop"
    rc = cli_main(["teleop", "--task", "push", "--device", "keyboard", "--out", str(out), "--max-seconds", "90"])
    thread.join(timeout=30)
    assert not errors, errors
    assert rc == 0

    infos = VtDataset(out).episodes()
    assert len(infos) == 1 and infos[0].mode == "teleop_success" and infos[0].success
    _ep = VtDataset(out).episode(0)
    table, videos = _ep.columns, _ep.videos
    actions = np.asarray(table[schema.ACTION_KEY])
    step = TwistConfig().linear_speed / 30
    assert np.sum(np.isclose(actions[:, 0], step, rtol=1e-4)) >= 20  # +x at full speed while W was typed
    assert np.sum(np.isclose(actions[:, 2], step, rtol=1e-4)) >= 9  # +z
    assert np.all(actions[:, 1] == 0)  # nothing typed for y
    assert actions[-1, 7] == pytest.approx(1.0)  # the hand closed

    # The viewer's own shortcuts (W wireframe, R reflections, H convex hulls, ...) were undone.
    for before, after in zip(seen["flags"], seen["after"], strict=True):
        np.testing.assert_array_equal(before, after)

    # The overlay shows the scene camera bottom-left and the tactile images in a grid beside it:
    # the window showed what was recorded at that moment.
    shot = seen["shot"]
    if target := os.environ.get("VTDATA_SCREENSHOT"):
        cv2.imwrite(target, cv2.cvtColor(seen["live"], cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    height = shot.shape[0]
    fingers = VtDataset(out).fingers
    scene = videos[schema.SCENE_KEY][0]
    h, w = scene.shape[:2]
    th, tw = videos[schema.tactile_key(fingers[0])][0].shape[:2]
    regions = {schema.SCENE_KEY: (height - h, 0)}  # top, left of each image in the screenshot
    for k, finger in enumerate(fingers):
        row, col = divmod(k, 2)
        regions[schema.tactile_key(finger)] = (height - (2 - row) * th, w + col * tw)

    def error(key: str, index: int) -> float:
        image = videos[key][index]
        top, left = regions[key]
        crop = shot[top : top + image.shape[0], left : left + image.shape[1]]
        return float(np.abs(crop.astype(int) - image).mean())

    shown = [i for i in seen["shown"] if i < len(actions)]
    errors = {key: min(error(key, i) for i in shown) for key in regions}
    assert max(errors.values()) < 8, errors
    wrong = error(schema.SCENE_KEY, 0)  # the episode's first frame: the arm has moved since
    assert wrong > 2 * errors[schema.SCENE_KEY], (errors, wrong)
    assert shot[: height - 2 * th].std() > 10  # the 3-D view above them is drawn
