"""Teleoperation devices: a key-script session records what the script typed; device errors are clear."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.devices import DeviceError, KeyboardDevice, KeyScript, KeyScriptDevice
from teleop.devices.base import TwistConfig
from vtdata import schema
from vtdata.cli import main as cli_main
from vtdata.recorder import read_episode_infos
from vtdata.view import load_episode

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
    infos = read_episode_infos(out)
    assert len(infos) == 1 and infos[0].mode == "teleop" and infos[0].task == "push"
    _, table, _ = load_episode(out, 0)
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
    with pytest.raises(DeviceError, match=r"line 2: unknown key 'P'.*\n.*line 3: time 'soon'"):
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
    from vtdata.teleop_session import SessionState
    from vtdata.teleop_viewer import overlay_images, status_text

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


def test_shortcut_guard_undoes_the_viewer_toggles_of_the_device_keys_only():
    from teleop.devices.keyboard import key_name, valid_keys
    from vtdata.teleop_viewer import ShortcutGuard, viewer_shortcuts

    vis, rnd = viewer_shortcuts()
    assert vis["H"] == 0 and rnd["W"] == 1  # H: convex hulls, W: wireframe (MuJoCo's own tables)
    guard = ShortcutGuard(valid_keys())
    opt, scene = np.zeros(32, np.uint8), np.zeros(12, np.uint8)
    for key in (ord("W"), ord("H"), ord("W"), "J", 258):  # 258: Tab, the viewer's menus, not a device key
        name = key_name(key)
        if name in rnd:
            scene[rnd[name]] ^= 1  # what the viewer did on that press
        if name in vis:
            opt[vis[name]] ^= 1
        guard.on_key(key)
    assert guard.undo(opt, scene) == 4
    assert not opt.any() and not scene.any()
    assert guard.undo(opt, scene) == 0  # nothing pending
