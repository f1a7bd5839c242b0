"""From a recorded dataset to a trained world model through the CLI: train-encoder, encode, train-wm."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vtdata.cli import main as cli_main
from vtdata.collect.record import RecordConfig, record
from vtwm.latents import load_cache


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wm") / "push"
    record(RecordConfig(task="push", episodes=2, out=out, seed=5, failure_rate=0.0, max_seconds=2.0), progress=False)
    return out


def test_encode_then_train_and_resume(dataset, tmp_path, capsys):
    assert cli_main(["train-wm", "--dataset", str(dataset), "--out", str(tmp_path / "r")]) == 2
    assert "vtdata train-encoder" in capsys.readouterr().err  # tells what to run first
    assert cli_main(["train-encoder", str(dataset), "--steps", "20"]) == 0
    assert cli_main(["train-wm", "--dataset", str(dataset), "--out", str(tmp_path / "r")]) == 2
    assert "vtdata encode" in capsys.readouterr().err
    assert cli_main(["encode", str(dataset)]) == 0
    cache = next(p for p in (dataset / "latents").iterdir() if (p / "vision.npy").is_file())  # not "current"
    data = load_cache(cache)
    frames = 2 * 60  # two 2 s episodes at 30 Hz
    assert np.load(cache / "vision.npy", mmap_mode="r").shape[0] == frames
    assert len(data) == 2 * 5 and sorted(set(data.groups)) == [0, 1]  # five 6 Hz phases per episode
    assert data.vision[0].shape[1:] == (24, 16) and data.tactile[0].shape[1:] == (4 * 12, 16)  # 4x6 + 4 x 3x4 tokens
    assert data.actions[0].shape[1:] == (5, 8)
    run = tmp_path / "run"
    argv = ["train-wm", "--dataset", str(dataset), "--out", str(run), "--steps", "4", "--batch-size", "2"]
    assert cli_main(argv) == 0
    assert cli_main(argv) == 2 and "--resume" in capsys.readouterr().err  # no silent overwrite
    more = [*argv[:-4], "--steps", "6", "--batch-size", "2", "--resume"]
    config = json.loads((run / "config.json").read_text())
    older = {**config, "train": {k: v for k, v in config["train"].items() if not k.startswith("plan_")}}
    (run / "config.json").write_text(json.dumps(older))  # a run from before the plan settings existed
    assert cli_main([*more, "--plan-rank-weight", "2"]) == 2  # a newer setting changed is still refused
    assert "train.plan_rank_weight: run has None, asked for 2.0" in capsys.readouterr().err
    assert cli_main(more) == 0  # at their defaults, newer settings are what the run trained with
    rows = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3, 4, 5, 6]
    config = json.loads((run / "config.json").read_text())
    assert config["model"]["vision_tokens"] == 24 and config["model"]["use_tactile"]
    vision_only = tmp_path / "v"
    argv = ["train-wm", "--dataset", str(dataset), "--out", str(vision_only), "--steps", "2", "--no-tactile"]
    assert cli_main([*argv, "--batch-size", "2"]) == 0
    assert not json.loads((vision_only / "config.json").read_text())["model"]["use_tactile"]
    assert cli_main([*argv, "--token-norm", "tactile"]) == 2  # the vision-only model has nothing to feel with
    assert (
        "--token-norm tactile: each of vision at most once (the vision-only model has no touch)"
        in capsys.readouterr().err
    )
    per_token = tmp_path / "per-token"
    argv = ["train-wm", "--dataset", str(dataset), "--out", str(per_token), "--steps", "2", "--batch-size", "2"]
    assert cli_main([*argv, "--token-norm", "tactile", "vision"]) == 0
    assert json.loads((per_token / "config.json").read_text())["model"]["token_norm"] == ["tactile", "vision"]
    from vtwm.checkpoint import load_model

    model, _ = load_model(per_token / "ckpt.pt")
    assert model.tactile_shift.shape == data.tactile[0].shape[1:]  # (St, Dt): each token's own rest
    assert model.vision_shift.shape == data.vision[0].shape[1:] and model.action_shift.shape == (8,)
    assert cli_main([*argv, "--token-norm", "tactile", "vision", "--resume"]) == 0  # its own settings resume
    assert cli_main([*argv, "--resume"]) == 2  # per channel: another model
    assert "model.token_norm: run has ['tactile', 'vision'], asked for []" in capsys.readouterr().err


def test_train_wm_fine_tunes_the_tactile_encoder_from_cached_frames(dataset, tmp_path, capsys):
    import torch

    if not (dataset / "encoders" / "tactile.pt").exists():
        assert cli_main(["train-encoder", str(dataset), "--steps", "5"]) == 0
    assert cli_main(["encode", str(dataset)]) == 0  # no frames kept
    argv = ["train-wm", "--dataset", str(dataset), "--steps", "2", "--batch-size", "2", "--finetune-tactile"]
    assert cli_main([*argv, "--out", str(tmp_path / "a")]) == 2
    assert "--tactile-frames" in capsys.readouterr().err
    assert cli_main([*argv, "--out", str(tmp_path / "b"), "--no-tactile"]) == 2
    assert cli_main(["encode", str(dataset), "--tactile-frames"]) == 0
    cache = dataset / "latents" / (dataset / "latents" / "current").read_text().strip()
    assert np.load(cache / "tactile_frames.npy", mmap_mode="r").shape == (2 * 60, 4, 120, 160, 3)
    data = load_cache(cache, tactile_frames=True)
    assert data.tactile_frames[0].shape == (len(data.vision[0]), 4, 120, 160, 3)
    assert cli_main([*argv, "--out", str(tmp_path / "c")]) == 0
    ckpt = torch.load(tmp_path / "c" / "ckpt.pt", weights_only=True)
    assert ckpt["train_config"]["finetune_tactile"] and ckpt["tactile_encoder"] is not None
    assert any(k.startswith("online.encoder") for k in ckpt["tactile_encoder"])


def test_encode_with_pretrained_adapters(dataset, tmp_path):
    """`vtdata encode --vision cosmos:... --tactile sparsh:...` (random-weight stand-ins for the weights)."""
    import torch
    from test_encoders import _TinyCosmosDecoder, _TinyCosmosEncoder, _TinySparsh

    cosmos, sparsh = tmp_path / "cosmos", tmp_path / "sparsh"
    cosmos.mkdir()
    sparsh.mkdir()
    torch.jit.script(_TinyCosmosEncoder(16)).save(str(cosmos / "encoder.jit"))
    torch.jit.script(_TinyCosmosDecoder(16)).save(str(cosmos / "decoder.jit"))
    torch.jit.script(_TinySparsh(8)).save(str(sparsh / "sparsh.jit"))
    argv = ["encode", str(dataset), "--vision", f"cosmos:{cosmos}", "--tactile", f"sparsh:{sparsh}", "--tactile-frames"]
    assert cli_main(argv) == 0
    current = dataset / "latents" / (dataset / "latents" / "current").read_text().strip()
    data = load_cache(current, tactile_frames=True)
    raw = np.load(current / "tactile_frames.npy", mmap_mode="r")
    pairs = data.tactile_frames[1]  # phase 1 of episode 0: frames 1, 6, 11, ...
    assert pairs.shape == (len(data.vision[1]), 4, 2, 120, 160, 3)  # Sparsh reads (earlier, now) pairs
    np.testing.assert_array_equal(pairs[2, :, 0], raw[11 - 5])
    np.testing.assert_array_equal(pairs[0, :, 0], raw[0])  # clamped to the episode's first frame
    assert data.vision[0].shape[1:] == (16 * 16, 16)  # 256x256 / 16
    assert data.tactile[0].shape[1:] == (4 * 196, 8)  # four sensors of 14x14 patch tokens
    info = json.loads((current / "cache.json").read_text())
    assert info["identities"]["scene"].startswith("cosmos:") and info["identities"]["tactile"].startswith("sparsh:")
    assert cli_main(["encode", str(dataset), "--vision", "clip"]) == 2
