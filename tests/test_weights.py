"""Weight files never run code: hostile pickles are refused before they execute; damaged files are one error."""

from __future__ import annotations

import os
import pickle
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from vtwm.checkpoint import load_model
from vtwm.data import LatentEpisodes
from vtwm.encoders import ConvAEConfig, ConvAutoencoder
from vtwm.errors import InvalidWeights
from vtwm.model import preset
from vtwm.train import TrainConfig, Trainer
from vtwm.weights import load_weights


class _Payload:
    """Unpickling this calls ``open(marker, "w")``: a stand-in for any code an attacker wants run."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _hostile_file(path: Path, marker: Path, wrap: dict | None = None) -> Path:
    """A torch-save zip whose pickle runs ``open(marker, 'w')`` when fully unpickled."""
    torch.save({**(wrap or {}), "model": _Payload(marker)}, path)
    return path


def _checkpoint(tmp_path: Path) -> Path:
    cfg = preset("tiny", vision_tokens=4, vision_dim=4, tactile_tokens=2, tactile_dim=4)
    g = torch.Generator().manual_seed(0)
    n = 12
    data = LatentEpisodes(
        vision=[torch.randn(n, 4, 4, generator=g).numpy()],
        actions=[torch.randn(n, cfg.action_chunk, 8, generator=g).numpy()],
        tactile=[torch.randn(n, 2, 4, generator=g).numpy()],
        identity="test",
    )
    trainer = Trainer(data, cfg, TrainConfig(steps=2, warmup=0, val_fraction=0.0), tmp_path / "run")
    trainer.fit(progress=False)
    return tmp_path / "run" / "ckpt.pt"


def test_a_hostile_checkpoint_is_refused_without_running_its_payload(tmp_path):
    marker = tmp_path / "pwned"
    path = _hostile_file(tmp_path / "ckpt.pt", marker)
    # the payload is real: plain pickle loading (what weights_only=False did) runs it
    torch.load(path, weights_only=False)["model"].close()
    assert marker.exists()
    marker.unlink()
    with pytest.raises(InvalidWeights, match="cannot run code"):
        load_model(path)
    assert not marker.exists()


def test_a_hostile_autoencoder_file_is_refused_without_running_its_payload(tmp_path):
    marker = tmp_path / "pwned"
    path = _hostile_file(tmp_path / "scene.pt", marker, {"config": {}, "name": "scene"})
    with pytest.raises(InvalidWeights, match=re.escape(str(path))):
        ConvAutoencoder.load(path)
    assert not marker.exists()


def test_the_cli_refuses_a_hostile_checkpoint_in_one_line(tmp_path):
    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    run.mkdir()
    _hostile_file(run / "ckpt.pt", marker)
    proc = subprocess.run(
        [sys.executable, "-m", "vtdata", "eval-rollouts", "--checkpoint", str(run / "ckpt.pt")],
        capture_output=True,
        text=True,
        env={**os.environ},
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not marker.exists()


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "not_a_dict", "missing_keys"])
def test_damaged_checkpoints_give_one_clear_error(tmp_path, damage):
    good = _checkpoint(tmp_path)
    bad = tmp_path / "bad.pt"
    if damage == "truncated":
        bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    elif damage == "garbage":
        bad.write_bytes(os.urandom(4096))
    elif damage == "empty":
        bad.write_bytes(b"")
    elif damage == "not_a_dict":
        torch.save([1, 2, 3], bad)
    else:
        torch.save({"model": {}}, bad)
    with pytest.raises(InvalidWeights, match="not a valid world-model checkpoint"):
        load_model(bad)


def test_real_checkpoints_and_autoencoders_still_load(tmp_path):
    model, ckpt = load_model(_checkpoint(tmp_path))
    assert ckpt["step"] == 2 and model.config.vision_tokens == 4
    ae = ConvAutoencoder(ConvAEConfig(input_hw=(32, 32), levels=2), "scene")
    ae.save(tmp_path / "ae.pt")
    again = ConvAutoencoder.load(tmp_path / "ae.pt")
    assert again.identity == ae.identity


def test_load_weights_rejects_plain_pickles(tmp_path):
    path = tmp_path / "plain.pkl"
    path.write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(InvalidWeights, match=r"plain\.pkl"):
        load_weights(path, "checkpoint")
