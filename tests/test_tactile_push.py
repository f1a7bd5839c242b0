"""Tactile images in the push task: exactly the background without contact, an imprint with it."""

import numpy as np
import pytest

from teleop import demos
from teleop.env import EnvConfig, SimEnv
from teleop.tactile import TactileConfig


@pytest.fixture(scope="module")
def noiseless_env():
    env = SimEnv("push", EnvConfig(render_camera=False, tactile=TactileConfig(noise_std=0.0)))
    yield env
    env.close()


def test_images_equal_background_without_contact_and_differ_with_it(noiseless_env):
    env = noiseless_env
    frame = env.reset(0)
    demo = demos.load("push", "success", env.config.ctrl_dt, seed=0)
    demo.reset(frame)
    touched = untouched = 0
    normals, strengths = [], []
    while (action := demo.act(frame)) is not None:
        frame = env.step(action)
        for k, sensor in enumerate(env.sensors):
            image = frame.tactile[sensor.tip.finger]
            diff = np.abs(image.astype(int) - sensor.background.astype(int))
            force = frame.tactile_force[3 * k]
            if k == 2:
                normals.append(force)
                strengths.append(diff.sum())
            if force <= 0:
                assert diff.max() == 0, f"{sensor.tip.finger}: image differs from background without contact"
                untouched += 1
            elif sensor.last_indentation.max() > 2e-4:  # the pad itself is pressed >= 0.2 mm
                assert diff.max() > 10, f"{sensor.tip.finger}: {force:.2f} N left no visible imprint"
                touched += 1
    assert touched > 10 and untouched > 10
    normals, strengths = np.array(normals), np.array(strengths)
    # imprint strength rises and falls with the recorded normal force of the middle finger
    assert np.corrcoef(normals, strengths)[0, 1] > 0.5


def test_noise_is_seeded(push_env):
    a = push_env.reset(5).tactile["index"]
    b = push_env.reset(5).tactile["index"]
    c = push_env.reset(6).tactile["index"]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
