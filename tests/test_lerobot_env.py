"""The LeRobot env plugin (``lerobot_env_vtdata``, installed by the set-up): ``--env.type=vtdata``, every
feature a policy was trained on reaching it, and ``lerobot-train`` -> ``lerobot-eval`` in our simulator."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from vtdata.collect.record import RecordConfig, record
from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset

BIN = Path(sys.executable).parent


def _vtdata_env_config(**kwargs):
    from lerobot.envs.configs import EnvConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()  # what lerobot-eval / lerobot-train do at start
    return EnvConfig.get_choice_class("vtdata")(**kwargs)


def test_every_dataset_feature_reaches_the_policy_through_lerobots_env_path(tmp_path):
    from lerobot.envs.utils import preprocess_observation

    out = tmp_path / "ds"
    record(RecordConfig(task="push", episodes=1, out=out, max_seconds=0.2, failure_rate=0.0), progress=False)
    features = VtDataset(out).features
    cfg = _vtdata_env_config(task="push", episode_length=5)
    assert cfg.gym_id == "vtdata/Push-v0"
    envs = cfg.create_envs(n_envs=2, use_async_envs=False)["vtdata"][0]
    obs, _ = envs.reset(seed=[1, 2])
    pre, _ = cfg.get_env_processors()
    batch = pre(preprocess_observation(obs))  # as lerobot_eval.rollout does
    wanted = [k for k in features if k.startswith("observation.")]
    assert set(wanted) <= set(batch), set(wanted) - set(batch)
    for key in wanted:
        shape = tuple(features[key]["shape"])
        if features[key]["dtype"] == "video":  # channel first in [0, 1], as LeRobot's loader gives them
            shape = (shape[2], shape[0], shape[1])
        assert tuple(batch[key].shape) == (2, *shape), key
    assert float(batch[schema.FORCE_KEY].abs().sum()) == float(np.abs(obs["robot_state"]["tactile_force"]).sum())
    envs.close()


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """An ACT policy trained for 2 steps by lerobot-train on a 2-episode push recording, evaluated in the
    vtdata simulator during training (``--env.type=vtdata``)."""
    root = tmp_path_factory.mktemp("lerobot")
    data = root / "push"
    record(RecordConfig(task="push", episodes=2, out=data, max_seconds=2.0, failure_rate=0.0), progress=False)
    train = [str(BIN / "lerobot-train"), "--dataset.repo_id=vtdata/push", f"--dataset.root={data}",
             "--dataset.video_backend=pyav", "--policy.type=act", "--policy.device=cpu", "--policy.push_to_hub=false",
             "--policy.pretrained_backbone_weights=null", "--policy.chunk_size=5", "--policy.n_action_steps=5",
             "--steps=2", "--batch_size=2", f"--output_dir={root / 'run'}", "--wandb.enable=false",
             "--save_freq=2", "--num_workers=0",
             # evaluation during training, in the vtdata simulator
             "--env.type=vtdata", "--env.task=push", "--env.episode_length=5", "--env_eval_freq=2",
             "--eval.n_episodes=1", "--eval.batch_size=1"]  # fmt: skip
    result = subprocess.run(train, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "pc_success" in result.stdout + result.stderr  # LeRobot's evaluation ran and reported
    assert (root / "run" / "eval" / "videos_step_000002" / "vtdata_0" / "eval_episode_0.mp4").is_file()
    return root / "run" / "checkpoints" / "last" / "pretrained_model"


def test_lerobot_train_then_lerobot_eval_run_a_policy_in_the_vtdata_simulator(trained, tmp_path):
    inputs = json.loads((trained / "config.json").read_text())["input_features"]
    assert schema.FORCE_KEY in inputs and schema.tactile_key("index") in inputs
    evaluate = [str(BIN / "lerobot-eval"), f"--policy.path={trained}", "--policy.device=cpu", "--env.type=vtdata",
                "--env.task=push", "--env.episode_length=10", "--eval.n_episodes=2", "--eval.batch_size=2",
                f"--output_dir={tmp_path / 'eval'}"]  # fmt: skip
    result = subprocess.run(evaluate, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    overall = info.get("overall", info)
    assert overall["n_episodes"] == 2 and 0.0 <= overall["pc_success"] <= 100.0


def test_eval_policy_reports_each_policy_over_the_same_seeds(trained, tmp_path, capsys):
    from vtdata.cli import main as cli_main

    out = tmp_path / "report.json"
    argv = ["eval-policy", "--task", "push", "--policy", str(trained), str(trained.parent.parent / "000002" / "pretrained_model"),
            "--episodes", "2", "--episode-length", "5", "--workers", "2", "--videos", "1", "--out", str(out),
            "--save", str(tmp_path / "rollouts.rrd")]  # fmt: skip
    assert cli_main(argv) == 0
    report = json.loads(out.read_text())
    assert set(report["models"]) == {"run/last", "run/000002"} and "run/last vs run/000002" in report["paired"]
    for model in report["models"].values():
        assert [r["seed"] for r in model["per_episode"]] == [20000, 20001]
        lo, hi = model["ci95"]
        assert 0.0 <= lo <= model["success_rate"] <= hi <= 1.0
        assert [r["length"] for r in model["per_episode"]] == [5, 5] and model["mean_length"] == 5  # cut at 5
        (video,) = model["videos"]  # --videos 1: LeRobot's rollout video, of the scene camera
        assert Path(video).stat().st_size > 1000
    assert "| 20001 | no (5) | no (5) |" in out.with_suffix(".md").read_text()
    from collections import Counter

    import rerun.chunk as rrc

    frames: Counter = Counter()  # the Rerun view: each policy's rollout video, a frame reference per frame
    for chunk in rrc.RrdReader(tmp_path / "rollouts.rrd").store().stream():
        if "video_time" in chunk.timeline_names:
            frames[chunk.entity_path] += chunk.num_rows
    assert frames == {"/run_last/seed_20000": 5, "/run_000002/seed_20000": 5}, frames
    png = cv2.imread(str(out.with_suffix(".png")))
    assert png is not None and png.shape[2] == 3 and (png < 128).any()  # bars, whiskers and labels drawn
    capsys.readouterr()
    assert cli_main(["eval-policy", "--task", "push", "--policy", str(tmp_path)]) == 2
    assert "no config.json" in capsys.readouterr().err


def test_a_policy_dataset_carries_the_tactile_force_in_the_state_that_act_reads(tmp_path):
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vtdata.dataset.derive import policy_dataset
    from vtdata.errors import VtdataError
    from vtdata.eval.policy import touch_in_state

    data = tmp_path / "push"
    record(RecordConfig(task="push", episodes=1, out=data, max_seconds=0.5, failure_rate=0.0), progress=False)
    touch = policy_dataset(data, tmp_path / "touch", cameras=False, touch="state")
    none = policy_dataset(data, tmp_path / "none", cameras=False, touch="none")
    original = LeRobotDataset("a", root=data, video_backend="pyav")
    derived = LeRobotDataset("b", root=touch)
    assert not derived.meta.video_keys and tuple(derived.meta.features[schema.STATE_KEY]["shape"]) == (43,)
    assert derived.meta.features[schema.STATE_KEY]["names"][-3:] == ["ring.normal", "ring.shear_x", "ring.shear_y"]
    for i in (0, 7):
        want = torch.cat([original[i][schema.STATE_KEY], original[i][schema.FORCE_KEY].reshape(-1)])
        torch.testing.assert_close(derived[i][schema.STATE_KEY], want)
    assert len(derived.meta.stats[schema.STATE_KEY]["mean"]) == 43  # LeRobot normalizes with them
    assert schema.FORCE_KEY not in LeRobotDataset("c", root=none).meta.features
    # the env side: the plugin appends the force to the state as the dataset has it
    cfg = _vtdata_env_config(task="push", touch_in_state=True)
    pre, _ = cfg.get_env_processors()
    obs = {"observation.state": torch.zeros(2, 31), "observation.robot_state": {"tactile_force": torch.ones(2, 12)}}
    out = pre(obs)
    assert out[schema.STATE_KEY].shape == (2, 43) and float(out[schema.STATE_KEY][:, 31:].sum()) == 24.0

    class Policy:  # what touch_in_state reads of a PreTrainedConfig
        def __init__(self, size):
            self.input_features = {schema.STATE_KEY: type("F", (), {"shape": (size,)})()}

    assert touch_in_state(Policy(43), tmp_path) and not touch_in_state(Policy(31), tmp_path)
    with pytest.raises(VtdataError, match=r"has 40 values; a vtdata policy's has 31 .* or 43"):
        touch_in_state(Policy(40), tmp_path)
    with pytest.raises(VtdataError, match="Valid: feature, none, state"):
        policy_dataset(data, tmp_path / "x", touch="image")
