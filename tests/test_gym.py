"""The Gymnasium environments: every task registered, Gymnasium's own checker passes, a reset from a
seed is the recorder's episode from that seed, episodes terminate on success and truncate in time."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vtdata.envs  # noqa: F401  (registers vtdata/<Task>-v0)
from teleop.tasks import names
from vtdata.collect.record import RecordConfig, record
from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.envs import env_id


def test_every_task_is_registered():
    assert {env_id(t) for t in names()} <= set(gymnasium.registry)
    assert env_id("press_button") == "vtdata/PressButton-v0"


def test_gymnasiums_checker_passes_and_spaces_are_the_datasets():
    env = gymnasium.make("vtdata/Push-v0", render_mode="rgb_array", max_seconds=0.5)
    check_env(env.unwrapped, skip_render_check=False)
    obs, info = env.reset(seed=3)
    assert set(obs) == {schema.SCENE_KEY, *(schema.tactile_key(f) for f in schema.FINGERS), schema.STATE_KEY,
                        schema.FORCE_KEY, schema.ENV_KEY}  # fmt: skip
    assert obs[schema.SCENE_KEY].shape == env.render().shape == (192, 320, 3) and info["seed"] == 3
    assert env.action_space.shape == (8,)
    steps, truncated, terminated = 0, False, False
    while not (truncated or terminated):
        _, reward, terminated, truncated, info = env.step(np.array([0, 0, 0, 1, 0, 0, 0, 0], np.float32))
        steps += 1
        assert reward == float(info["is_success"])
    assert truncated and not terminated and steps == 15  # 0.5 s at 30 Hz, nothing done
    assert env.unwrapped.episode_lengths == {3: 15}  # what eval-policy reports as the episode's length
    env.reset()  # an episode without a seed is not one of the evaluation's
    for _ in range(15):
        env.step(np.array([0, 0, 0, 1, 0, 0, 0, 0], np.float32))
    assert env.unwrapped.episode_lengths == {3: 15}
    env.close()


def test_a_reset_from_a_seed_is_the_recorded_episode_from_it(tmp_path):
    out = tmp_path / "ds"
    record(RecordConfig(task="push", episodes=1, out=out, max_seconds=0.3, failure_rate=0.0), progress=False)
    ds = VtDataset(out)
    (episode,) = ds.episodes()
    first = ds.episode(0, []).columns
    env = gymnasium.make("vtdata/Push-v0")
    obs, _ = env.reset(seed=episode.seed)
    for key in (schema.STATE_KEY, schema.ENV_KEY, schema.FORCE_KEY):
        np.testing.assert_allclose(obs[key], np.asarray(first[key][0]), atol=1e-6, err_msg=key)
    env.close()


def test_bad_settings_are_named():
    from vtdata.envs import VtdataEnv

    with pytest.raises(ValueError, match="render_mode must be rgb_array"):
        VtdataEnv("push", render_mode="human")
    with pytest.raises(ValueError, match="max_seconds must be > 0"):
        VtdataEnv("push", max_seconds=0)


@pytest.mark.parametrize("vector", ["sync", "async"])
def test_vector_envs_step_batches_of_the_same_episodes(vector):
    def make():
        return gymnasium.make("vtdata.envs:vtdata/Push-v0", max_seconds=0.2)  # a spawned worker imports it

    cls = gymnasium.vector.SyncVectorEnv if vector == "sync" else gymnasium.vector.AsyncVectorEnv
    kwargs = {} if vector == "sync" else {"context": "spawn"}
    envs = cls([make, make], **kwargs)
    obs, _ = envs.reset(seed=[5, 6])
    assert obs[schema.SCENE_KEY].shape == (2, 192, 320, 3) and obs[schema.STATE_KEY].shape == (2, 31)
    single = gymnasium.make("vtdata/Push-v0")
    first, _ = single.reset(seed=6)
    np.testing.assert_allclose(obs[schema.STATE_KEY][1], first[schema.STATE_KEY], atol=1e-6)
    step = envs.step(np.tile([0, 0, 0, 1, 0, 0, 0, 0], (2, 1)).astype(np.float32))
    assert step[1].shape == (2,) and step[2].shape == (2,) and "is_success" in step[4]
    envs.close()
    single.close()
