"""The keyboard session in MuJoCo's passive viewer: the scene camera, the four tactile images and a
status panel drawn over the 3-D view.

MuJoCo's viewer binds nearly every letter to a rendering or visualization toggle (W wireframe,
S shadows, H convex hulls, ...). :class:`ShortcutGuard` holds the flags of the keys the teleop
device uses while they are typed, so driving the robot does not change how the scene is drawn;
keys the device does not use keep their viewer meaning (Tab still shows the viewer's menus).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable

import numpy as np

from teleop.devices.base import DeviceError
from teleop.devices.keyboard import KeyboardDevice, key_name, valid_keys
from teleop.env import Frame, SimEnv
from vtdata.collect.session import SessionState, run_session
from vtdata.dataset.reader import EpisodeRecord
from vtdata.dataset.recorder import Recorder


def viewer_shortcuts() -> tuple[dict[str, int], dict[str, int]]:
    """The viewer's one-key toggles: key name -> index in ``mjvOption.flags`` and in ``mjvScene.flags``."""
    import mujoco

    def table(strings) -> dict[str, int]:
        return {s[2].upper(): i for i, s in enumerate(strings) if s[2].strip()}

    return table(mujoco.mjVISSTRING), table(mujoco.mjRNDSTRING)


class ShortcutGuard:
    """Keeps the viewer's flags that the device's keys toggle as they were while those keys are typed.

    A press's toggle reaches the flags some time after :meth:`on_key` sees the press (the viewer's
    thread applies it, the next sync copies it over or back), so flipping a flag back once per
    press races with it. Instead, for ``hold_s`` after each press of a device key the flags those
    keys toggle are set back to the values they had before; at other times a change (from the
    viewer's menus) is taken as the new value to keep.

    :meth:`on_key` runs in the viewer's thread (its key callback); :meth:`undo` in the session's
    thread, under the viewer's lock, after each sync.

    Args:
        keys: Key names the device uses.
        hold_s: How long after a press its flags are held [s].
        clock: Monotonic time [s] (for tests).
    """

    def __init__(self, keys: Iterable[str], hold_s: float = 1.0, clock: Callable[[], float] = time.monotonic) -> None:
        vis, rnd = viewer_shortcuts()
        keys = set(keys)
        self.vis = {k: i for k, i in vis.items() if k in keys}
        self.rnd = {k: i for k, i in rnd.items() if k in keys}
        self._vis_idx = sorted(set(self.vis.values()))
        self._rnd_idx = sorted(set(self.rnd.values()))
        self.hold_s, self._clock = hold_s, clock
        self._pressed: float | None = None
        self._kept: tuple[np.ndarray, np.ndarray] | None = None
        self._lock = threading.Lock()

    def on_key(self, key: int | str) -> None:
        name = key_name(key)
        if name in self.vis or name in self.rnd:
            with self._lock:
                self._pressed = self._clock()

    def undo(self, opt_flags: np.ndarray, scene_flags: np.ndarray) -> int:
        """Set the device keys' flags back to their kept values while a press is recent (else keep
        what they are now); returns how many flags were set back. The first call only keeps them."""
        with self._lock:
            pressed = self._pressed
        now = (opt_flags[self._vis_idx].copy(), scene_flags[self._rnd_idx].copy())
        if self._kept is None or pressed is None or self._clock() - pressed > self.hold_s:
            self._kept = now
            return 0
        kept_vis, kept_rnd = self._kept
        changed = int(np.sum(now[0] != kept_vis) + np.sum(now[1] != kept_rnd))
        opt_flags[self._vis_idx], scene_flags[self._rnd_idx] = kept_vis, kept_rnd
        return changed


def status_text(frame: Frame, state: SessionState, fingers: list[str]) -> tuple[str, str]:
    """The status panel's two columns (labels, values): recording or not, episodes saved, the live
    success predicate, per-finger normal force."""
    rec = f"REC {state.frames} frames" if state.recording else "off (B starts)"
    if state.mark is not None:
        rec += ", marked " + ("success" if state.mark else "failure")
    labels = ["recording", "episodes", "success", *fingers]
    values = [rec, str(state.episodes), str(bool(frame.success))]
    values += [f"{abs(frame.tactile_force[3 * k]):.1f} N" for k in range(len(fingers))]
    return "\n".join(labels), "\n".join(values)


def overlay_images(frame: Frame, fingers: list[str], tactile_step: int = 1) -> list:
    """(viewport, image) pairs along the window's bottom edge: the scene camera, then the tactile
    images in a 2-column grid to its right (first two fingers on top), at 1/``tactile_step`` size."""
    import mujoco

    out, left = [], 0
    if frame.scene is not None:
        h, w = frame.scene.shape[:2]
        out.append((mujoco.MjrRect(0, 0, w, h), frame.scene))
        left = w
    images = [frame.tactile[f] for f in fingers if frame.tactile.get(f) is not None]
    rows = (len(images) + 1) // 2
    for k, image in enumerate(images):
        small = np.ascontiguousarray(image[::tactile_step, ::tactile_step])
        h, w = small.shape[:2]
        row, col = divmod(k, 2)
        out.append((mujoco.MjrRect(left + col * w, (rows - 1 - row) * h, w, h), small))
    return out


class TeleopViewer:
    """MuJoCo's passive viewer around a session: keys go to the device, each step redraws.

    Args:
        env: The simulation (its model and data are shown).
        device: Receives the viewer's key presses.
        show_menus: Start with the viewer's side menus shown (Tab toggles them).
        fast: Draw without shadows and reflections (with software OpenGL they cost more than the
            simulation; the menus turn them back on).
    """

    def __init__(self, env: SimEnv, device: KeyboardDevice, show_menus: bool = False, fast: bool = True) -> None:
        import mujoco.viewer

        self.env, self.device = env, device
        self.guard = ShortcutGuard(valid_keys())

        def on_key(key: int) -> None:
            self.guard.on_key(key)
            device.press(key)

        before = set(threading.enumerate())
        try:
            self.handle = mujoco.viewer.launch_passive(
                env.model, env.data, key_callback=on_key, show_left_ui=show_menus, show_right_ui=show_menus
            )
        except Exception as exc:  # no display, no GL context
            raise DeviceError(
                f"Could not open the MuJoCo viewer ({type(exc).__name__}: {exc}); the keyboard device needs a "
                "display. Headless, use --device keyscript:FILE"
            ) from exc
        self._threads = [t for t in threading.enumerate() if t not in before]  # the viewer's window thread
        with self.handle.lock():  # start looking at the workspace from the front left (the mouse moves it)
            cam = self.handle.cam
            cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = env.config.camera_target, 1.5, 225.0, -28.0
        if fast:
            import mujoco

            with self.handle.lock():  # the scene's flags reach the viewer's through user_scn
                for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                    self.handle.user_scn.flags[flag] = 0
        with self.handle.lock():  # the flags to hold from the start
            self.guard.undo(self.handle.opt.flags, self.handle.user_scn.flags)

    def on_step(self, frame: Frame, state: SessionState) -> bool:
        """Redraw; False once the window is closed."""
        handle = self.handle
        if not handle.is_running():
            return False
        handle.set_texts((None, None, *status_text(frame, state, self.env.fingers)))
        handle.set_images(overlay_images(frame, self.env.fingers))
        # after sync() has copied the viewer's flags into user_scn, so the next sync() copies them back
        with handle.lock():
            handle.sync()
            self.guard.undo(handle.opt.flags, handle.user_scn.flags)
        return True

    def close(self, timeout: float = 10.0) -> None:
        """Close the window and wait for its thread (exiting while it tears down GL can crash)."""
        self.handle.close()
        for thread in self._threads:
            thread.join(timeout)


def run_with_viewer(
    env: SimEnv, device: KeyboardDevice, recorder: Recorder, seed: int, max_seconds: float
) -> list[EpisodeRecord]:
    """Open the viewer (keys go to ``device``) and run the session at real time until it closes."""
    viewer = TeleopViewer(env, device)
    try:
        return run_session(env, device, recorder, seed, max_seconds, realtime=True, on_step=viewer.on_step)
    finally:
        viewer.close()
