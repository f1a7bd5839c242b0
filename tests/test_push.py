import numpy as np
import pytest

from teleop import demos
from teleop.errors import InvalidName
from teleop.tasks import TASKS, load, names
from vtdata.collect.record import assign_modes, run_episode

SEEDS = range(10)


def _outcomes(env, mode):
    results = []
    for seed in SEEDS:
        demo = demos.load("push", mode, env.config.ctrl_dt, seed=seed)
        last = run_episode(env, demo, seed, 600, None)
        results.append(last.success)
    return results


def test_scripted_push_succeeds_in_8_of_10_seeds(fast_push_env):
    results = _outcomes(fast_push_env, "success")
    assert sum(results) >= 8, results


def test_hover_mode_fails_in_8_of_10_seeds(fast_push_env):
    results = _outcomes(fast_push_env, "hover")
    assert sum(results) <= 2, results


def test_reset_randomizes_object_and_robot(fast_push_env):
    a = fast_push_env.reset(0)
    b = fast_push_env.reset(1)
    assert not np.allclose(a.env_state[:3], b.env_state[:3])
    assert not np.allclose(a.arm_q, b.arm_q)
    c = fast_push_env.reset(0)
    np.testing.assert_array_equal(a.env_state, c.env_state)
    np.testing.assert_array_equal(a.arm_q, c.arm_q)


def test_unknown_task_and_mode_list_the_valid_names():
    with pytest.raises(InvalidName, match="Available tasks: " + ", ".join(sorted(TASKS))):
        load("pusj")
    with pytest.raises(InvalidName, match="hover, success, topple"):
        demos.load("push", "wobble")
    assert "push" in names()


@pytest.mark.parametrize(("n", "rate", "expected"), [(10, 0.3, 3), (4, 0.25, 1), (5, 0.0, 0), (3, 1.0, 3)])
def test_failure_rate_gives_round_f_times_n_failures(n, rate, expected):
    modes = assign_modes(n, rate, ("hover", "topple"), seed=7)
    assert sum(m != "success" for m in modes) == expected
    assert modes == assign_modes(n, rate, ("hover", "topple"), seed=7)
    if expected >= 2:
        assert {"hover", "topple"} <= set(modes)


def test_tasks_command_lists_push(capsys):
    from vtdata.cli import main

    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    from teleop.tasks import names

    lines = {line.split()[0]: line for line in out.splitlines()}
    assert sorted(lines) == names()
    assert "hover" in lines["push"] and "topple" in lines["push"]
