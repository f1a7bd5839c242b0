"""Test setup: offscreen rendering, and the offline Menagerie mirror beside the checkout when present."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("SVT_LOG", "1")
_mirror = Path(__file__).resolve().parents[1].parent / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _mirror.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_mirror)


@pytest.fixture(scope="session")
def push_env():
    """One push SimEnv with camera and tactile rendering, shared by tests that only reset and step it."""
    from teleop.env import SimEnv

    env = SimEnv("push")
    yield env
    env.close()


@pytest.fixture(scope="session")
def fast_push_env():
    """A push SimEnv without image rendering (wrenches still computed), for sweeps over seeds."""
    from teleop.env import EnvConfig, SimEnv

    env = SimEnv("push", EnvConfig(render_camera=False, render_tactile=False))
    yield env
    env.close()
