"""Teleoperation devices: a key-script session records what the script typed; device errors are clear."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.devices import DeviceError, KeyboardDevice, KeyScript, KeyScriptDevice
from teleop.devices.base import TwistConfig
from vtdata.cli import main as cli_main
from vtdata.dataset import VtDataset, schema

SCRIPT = """
# start recording, move +x for 0.3 s, close the hand, stop; then a discarded try; then quit
0.10  B
0.20  W  down
0.50  W  up
0.60  H
1.00  B
1.10  B
1.20  X
1.30  ESCAPE
"""


def test_a_key_script_session_records_the_actions_it_typed(tmp_path, capsys):
    script = tmp_path / "keys.txt"
    script.write_text(SCRIPT)
    out = tmp_path / "teleop"
    assert cli_main(["teleop", "--task", "push", "--device", f"keyscript:{script}", "--out", str(out)]) == 0
    assert "Saved 1 episode" in capsys.readouterr().out
    infos = VtDataset(out).episodes()
    assert len(infos) == 1 and infos[0].mode == "teleop" and infos[0].task == "push"
    _ep = VtDataset(out).episode(0)
    table, _ = _ep.columns, _ep.videos
    actions = np.asarray(table[schema.ACTION_KEY])
    dt, speed = 1 / 30, TwistConfig().linear_speed
    assert len(actions) == round(0.9 / dt)  # frames from 0.1 s (B) to 1.0 s (B)
    t = 0.1 + dt * np.arange(len(actions))  # script time of each recorded frame
    moving = (t > 0.2 - 1e-6) & (t < 0.5 - 1e-6)
    np.testing.assert_allclose(actions[moving, 0], speed * dt, rtol=1e-5)  # +x at full speed while W was down
    np.testing.assert_allclose(actions[~moving, :3], 0.0, atol=1e-9)
    np.testing.assert_allclose(actions[:, 3:7], [[1, 0, 0, 0]] * len(actions), atol=1e-9)  # no rotation
    hand = actions[:, 7]
    closing = t > 0.6 - 1e-6  # H pressed at 0.6 s: the hand closes at 2 /s from that frame on
    assert np.all(hand[~closing] == 0) and hand[-1] == pytest.approx(closing.sum() * 2.0 * dt, abs=1e-5)
    assert np.all(np.diff(hand) >= 0)


def test_keyboard_presses_and_session_keys():
    dev = KeyboardDevice(TwistConfig(), hold=0.1)  # a press drives 3 steps
    dev.press(ord("w"))
    dev.press("q")
    dev.press("=")  # twice as fast
    dev.press("Y")
    from teleop.env import Frame

    frame = Frame(0, 0.0, None, {}, np.zeros(12), np.zeros(3), np.array([1.0, 0, 0, 0]), 0.0,
                  np.zeros(7), np.zeros(16), np.zeros(0), False, np.zeros((4, 3)), [])  # fmt: skip
    moves = [dev.act(frame) for _ in range(4)]
    assert [m.dpos[0] > 0 for m in moves] == [True, True, True, False]
    assert moves[0].dpos[0] == pytest.approx(2 * 0.10 / 30) and moves[0].dquat[3] > 0  # yaw +
    assert dev.commands() == ["mark_success"] and dev.commands() == []
    dev.press(256)  # Escape
    assert dev.act(frame) is None


def test_bad_devices_and_scripts_are_named():
    with pytest.raises(DeviceError, match=r"line 2: unknown key 'P'.*; line 3: time 'soon'"):
        KeyScript.parse("0.1 B\n0.2 P\nsoon W\n", "keys.txt")
    with pytest.raises(DeviceError, match=r"press\|down\|up"):
        KeyScript.parse("0.1 W sideways")
    from vtdata.cli.teleop import make_device

    with pytest.raises(DeviceError, match="Available devices: keyboard, spacemouse, gamepad"):
        make_device("joystick", 1 / 30)
    for name, hint in (("spacemouse", "pyspacemouse"), ("gamepad", "pygame")):
        try:
            make_device(name, 1 / 30)
        except DeviceError as exc:  # absent here: the message says what to install or plug in
            assert hint in str(exc) or "No " in str(exc)
    assert KeyScriptDevice(KeyScript.parse("0.5 W")).script.end == 0.5


def test_viewer_overlay_places_the_scene_and_a_grid_of_tactile_images():
    from teleop.env import Frame
    from vtdata.collect.session import SessionState
    from vtdata.collect.viewer import overlay_images, status_text

    tactile = {f: np.full((120, 160, 3), k, np.uint8) for k, f in enumerate(("thumb", "index", "middle", "ring"))}
    forces = np.zeros(12)
    forces[3] = 1.5
    frame = Frame(0, 0.0, np.zeros((192, 320, 3), np.uint8), tactile, forces, np.zeros(3), np.array([1.0, 0, 0, 0]),
                  0.0, np.zeros(7), np.zeros(16), np.zeros(0), True, np.zeros((4, 3)), [])  # fmt: skip
    pairs = overlay_images(frame, list(tactile))
    # (left, bottom, width, height) from the window's bottom-left corner: thumb, index on top
    assert [(r.left, r.bottom, r.width, r.height) for r, _ in pairs] == [
        (0, 0, 320, 192), (320, 120, 160, 120), (480, 120, 160, 120), (320, 0, 160, 120), (480, 0, 160, 120)
    ]  # fmt: skip
    assert [int(img[0, 0, 0]) for _, img in pairs[1:]] == [0, 1, 2, 3]
    labels, values = status_text(frame, SessionState(recording=True, frames=12, episodes=2, mark=False), list(tactile))
    assert labels.splitlines() == ["recording", "episodes", "success", "thumb", "index", "middle", "ring"]
    assert values.splitlines() == ["REC 12 frames, marked failure", "2", "True", "0.0 N", "1.5 N", "0.0 N", "0.0 N"]


def test_shortcut_guard_holds_the_flags_of_the_device_keys_while_they_are_typed():
    from teleop.devices.keyboard import key_name, valid_keys
    from vtdata.collect.viewer import ShortcutGuard, viewer_shortcuts

    vis, rnd = viewer_shortcuts()
    assert vis["H"] == 0 and rnd["W"] == 1  # H: convex hulls, W: wireframe (MuJoCo's own tables)
    now = [0.0]
    guard = ShortcutGuard(valid_keys(), hold_s=1.0, clock=lambda: now[0])
    opt, scene = np.zeros(32, np.uint8), np.zeros(12, np.uint8)
    scene[5] = 1  # a flag no device key toggles (G: fog)
    assert guard.undo(opt, scene) == 0  # the first call keeps the flags as they are

    def viewer(key) -> None:  # what the viewer does on a press
        name = key_name(key)
        if name in rnd:
            scene[rnd[name]] ^= 1
        if name in vis:
            opt[vis[name]] ^= 1

    for key in (ord("W"), ord("H"), ord("W"), ord("W")):
        guard.on_key(key)  # the press is seen ...
        assert guard.undo(opt, scene) == 0  # ... a sync comes before the viewer's toggle ...
        viewer(key)  # ... which lands after it
        now[0] += 0.1
        assert guard.undo(opt, scene) == 1  # set back all the same
        assert not opt.any() and scene.tolist() == [0] * 5 + [1] + [0] * 6
    guard.on_key(258)  # Tab (the viewer's menus) is not a device key
    now[0] += 2.0  # long after the last press: a change (from the menus) is the new value to keep
    scene[rnd["W"]] = 1
    assert guard.undo(opt, scene) == 0 and scene[rnd["W"]] == 1
    guard.on_key(ord("W"))
    viewer(ord("W"))
    assert guard.undo(opt, scene) == 1 and scene[rnd["W"]] == 1  # kept as the menu set it
    scene[5] = 0  # a flag of no device key changes while one is held: left as it is
    assert guard.undo(opt, scene) == 0 and scene[5] == 0


def rest_frame():
    from teleop.env import Frame

    return Frame(0, 0.0, None, {}, np.zeros(12), np.zeros(3), np.array([1.0, 0, 0, 0]), 0.0,
                 np.zeros(7), np.zeros(16), np.zeros(0), False, np.zeros((4, 3)), [])  # fmt: skip


class FakeSpaceMouse:
    """The slice of ``pyspacemouse`` the device uses. ``api=1``: ``open()`` returns True or False and
    ``read`` / ``close`` are module functions; ``api=2``: ``open()`` returns the device (with ``read``
    and ``close``) or raises when there is none."""

    def __init__(self, found: bool = True, api: int = 1) -> None:
        from types import SimpleNamespace

        self.found, self.api, self.closed = found, api, False
        self.state = SimpleNamespace(x=0.0, y=0.0, z=0.0, roll=0.0, pitch=0.0, yaw=0.0, buttons=[0, 0])
        device = SimpleNamespace(read=lambda: self.state, close=lambda: setattr(self, "closed", True))
        self._device = device

    def open(self):
        if self.api == 2:
            if not self.found:
                raise RuntimeError("No connected or supported devices found.")
            return self._device
        return self.found

    def read(self):
        assert self.api == 1
        return self.state

    def close(self) -> None:
        assert self.api == 1
        self.closed = True


@pytest.mark.parametrize("api", [1, 2])
def test_spacemouse_cap_and_buttons_map_to_wrist_hand_and_recording(monkeypatch, api):
    import sys

    from teleop.devices.base import DeviceNotFound
    from teleop.devices.spacemouse import SpaceMouseDevice

    monkeypatch.setitem(sys.modules, "pyspacemouse", FakeSpaceMouse(found=False, api=api))
    with pytest.raises(DeviceNotFound, match="No SpaceMouse found"):
        SpaceMouseDevice()
    fake = FakeSpaceMouse(api=api)
    monkeypatch.setitem(sys.modules, "pyspacemouse", fake)
    dev, frame, cfg = SpaceMouseDevice(), rest_frame(), TwistConfig()
    dev.reset(frame)
    fake.state.y, fake.state.z, fake.state.x = 1.0, 0.5, 0.02  # cap pushed away and half lifted; x in the deadzone
    a = dev.act(frame)
    np.testing.assert_allclose(a.dpos, [cfg.linear_speed * cfg.ctrl_dt, 0, 0.5 * cfg.linear_speed * cfg.ctrl_dt])
    np.testing.assert_allclose(a.dquat, [1, 0, 0, 0])
    fake.state.y = fake.state.z = fake.state.x = 0.0
    fake.state.yaw = -1.0  # twisted clockwise seen from above: yaw +
    assert dev.act(frame).dquat[3] == pytest.approx(np.sin(cfg.angular_speed * cfg.ctrl_dt / 2))
    fake.state.yaw, fake.state.buttons = 0.0, [1, 0]  # left button held: the hand closes
    hands = [dev.act(frame).hand for _ in range(3)]
    np.testing.assert_allclose(hands, cfg.hand_speed * cfg.ctrl_dt * np.arange(1, 4))
    fake.state.buttons = [1, 1]  # both: one toggle per press, however long held
    for _ in range(4):
        dev.act(frame)
    assert dev.commands() == ["toggle_record"]
    fake.state.buttons = [0, 1]  # right: opens
    assert dev.act(frame).hand < hands[-1]
    dev.close()
    assert fake.closed


class FakePygame:
    """The slice of ``pygame`` the gamepad device uses, with one pad whose axes and buttons a test sets."""

    def __init__(self, pads: int = 1) -> None:
        from types import SimpleNamespace

        self.axes, self.buttons = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0], [0] * 11  # triggers rest at -1
        pad = SimpleNamespace(
            init=lambda: None,
            get_numaxes=lambda: len(self.axes),
            get_axis=lambda i: self.axes[i],
            get_numbuttons=lambda: len(self.buttons),
            get_button=lambda i: self.buttons[i],
        )
        self.joystick = SimpleNamespace(init=lambda: None, quit=lambda: None, get_count=lambda: pads,
                                        Joystick=lambda i: pad)  # fmt: skip
        self.display = SimpleNamespace(init=lambda: None)
        self.event = SimpleNamespace(pump=lambda: None)


def test_gamepad_sticks_triggers_and_buttons_map_to_actions(monkeypatch):
    import sys

    from teleop.devices.base import DeviceNotFound
    from teleop.devices.gamepad import BUTTON_A, BUTTON_BACK, BUTTON_RB, BUTTON_START, GamepadDevice

    monkeypatch.setitem(sys.modules, "pygame", FakePygame(pads=0))
    with pytest.raises(DeviceNotFound, match="No gamepad found"):
        GamepadDevice()
    fake = FakePygame()
    monkeypatch.setitem(sys.modules, "pygame", fake)
    dev, frame, cfg = GamepadDevice(), rest_frame(), TwistConfig()
    dev.reset(frame)
    step = cfg.linear_speed * cfg.ctrl_dt
    a = dev.act(frame)  # at rest (triggers at -1): no motion
    np.testing.assert_allclose(a.dpos, 0.0)
    np.testing.assert_allclose(a.dquat, [1, 0, 0, 0])
    fake.axes[1], fake.axes[0] = -1.0, 0.05  # left stick up; a drift inside the deadzone
    np.testing.assert_allclose(dev.act(frame).dpos, [step, 0, 0])
    fake.axes[1], fake.axes[5] = 0.0, 1.0  # right trigger fully in: up
    np.testing.assert_allclose(dev.act(frame).dpos, [0, 0, step])
    fake.axes[5] = -1.0
    fake.buttons[BUTTON_RB] = 1  # right bumper: roll +
    assert dev.act(frame).dquat[1] == pytest.approx(np.sin(cfg.angular_speed * cfg.ctrl_dt / 2))
    fake.buttons[BUTTON_RB], fake.buttons[BUTTON_A] = 0, 1  # A held: closes the hand
    assert dev.act(frame).hand == pytest.approx(cfg.hand_speed * cfg.ctrl_dt)
    fake.buttons[BUTTON_A], fake.buttons[BUTTON_START] = 0, 1
    for _ in range(3):
        dev.act(frame)
    assert dev.commands() == ["toggle_record"]  # once per press
    fake.buttons[BUTTON_BACK] = 1
    assert dev.act(frame) is None and dev.commands() == ["quit"]
