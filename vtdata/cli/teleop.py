"""``vtdata teleop``: drive the robot yourself (or from a key script) and record demonstrations."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from vtdata.cli.fields import add_fields, from_args
from vtdata.cli.options import add_exist_options, exist_mode
from vtdata.collect.session import DEVICES, TeleopConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Drive the Franka + Allegro with a device and record episodes with the same recorder as "
        "`vtdata record`. keyboard opens the MuJoCo viewer (keys: W/S A/D R/F move, J/L I/K Q/E turn, H hand, "
        "=/- speed, B start/stop recording, Y/N mark success/failure, X discard, Z reset, Esc quit); "
        "keyscript:FILE plays timed key events headless."
    )
    add_fields(parser, TeleopConfig, required=("out",))
    add_exist_options(parser)
    parser.set_defaults(run=run)


def make_device(spec: str, ctrl_dt: float) -> Any:
    """The device named by ``spec`` (see DEVICES)."""
    from teleop.devices import KeyboardDevice, KeyScript, KeyScriptDevice
    from teleop.devices.base import DeviceError, TwistConfig

    config = TwistConfig(ctrl_dt=ctrl_dt)
    if spec == "keyboard":
        return KeyboardDevice(config)
    if spec == "spacemouse":
        from teleop.devices.spacemouse import SpaceMouseDevice

        return SpaceMouseDevice(config)
    if spec == "gamepad":
        from teleop.devices.gamepad import GamepadDevice

        return GamepadDevice(config)
    if spec.startswith("keyscript:"):
        return KeyScriptDevice(KeyScript.load(Path(spec.removeprefix("keyscript:"))), config)
    raise DeviceError(f"Unknown device {spec!r}. Available devices: {', '.join(DEVICES)}")


def run(args: argparse.Namespace) -> int:
    from teleop.env import SimEnv
    from vtdata.collect.record import recording_spec
    from vtdata.collect.session import run_session
    from vtdata.dataset.recorder import Recorder, check_output

    config = from_args(TeleopConfig, args)
    exist = exist_mode(args)
    check_output(config.out, exist)
    env = SimEnv(config.task)
    device = make_device(config.device, env.config.ctrl_dt)
    recorder = Recorder(config.out, recording_spec(env, config.codec), exist=exist)
    try:
        if config.device == "keyboard":
            from vtdata.collect.viewer import run_with_viewer

            saved = run_with_viewer(env, device, recorder, config.seed, config.max_seconds)
        else:
            saved = run_session(env, device, recorder, config.seed, config.max_seconds, realtime=False)
    finally:
        recorder.close()
        device.close()
        env.close()
    print(f"Saved {len(saved)} episode(s) into {config.out}")
    return 0
