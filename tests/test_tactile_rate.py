"""The tactile sensors sample at their own rate, decoupled from physics and control."""

import numpy as np
import pytest

from teleop.action import Action
from teleop.env import EnvConfig, SimEnv
from teleop.errors import InvalidConfig
from teleop.tactile.schedule import sample_steps


@pytest.mark.parametrize("rate", [30.0, 45.0, 60.0])
def test_sample_steps_tile_time_at_the_sensor_rate(rate):
    ctrl_dt, sim_dt = 1 / 30, 0.002
    steps = [s for k in range(90) for s in sample_steps(k, ctrl_dt, sim_dt, rate)]
    assert len(steps) == round(3.0 * rate)  # 3 s of control steps
    assert steps == sorted(set(steps))
    times = np.array(steps) * sim_dt
    np.testing.assert_allclose(times, np.arange(1, len(steps) + 1) / rate, atol=sim_dt)


def test_sixty_hz_sensor_gives_two_samples_per_frame():
    env = SimEnv("push", EnvConfig(render_camera=False, tactile_rate=60.0))
    frame = env.reset(0)
    assert len(frame.tactile_samples) == 1 and frame.tactile_samples[0].time == 0.0
    times = []
    for _ in range(10):
        frame = env.step(Action.hold(0.0))
        assert len(frame.tactile_samples) == 2
        times += [s.time for s in frame.tactile_samples]
        assert frame.tactile_samples[-1].time == pytest.approx(frame.time)
        assert frame.tactile["index"] is frame.tactile_samples[-1].images["index"]
    np.testing.assert_allclose(np.diff(times), 1 / 60, atol=0.0021)
    env.close()


def test_rate_outside_its_range_is_refused():
    with pytest.raises(InvalidConfig, match=r"tactile_rate must be in \[30, 60\] Hz"):
        EnvConfig(tactile_rate=120.0)
    with pytest.raises(InvalidConfig, match="tactile_rate"):
        EnvConfig(tactile_rate=10.0)
