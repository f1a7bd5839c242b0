"""Frame encoders: the offline conv autoencoder's shapes, identity and training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vtwm.encoders import ConvAEConfig, ConvAutoencoder, FrameDecoder, FrameEncoder, train_autoencoder
from vtwm.errors import VtwmError, WeightsNotFound


def _frames(n=16, h=120, w=160, seed=0):
    """Smooth synthetic images: a coloured blob on a gradient, at random places."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    out = np.zeros((n, h, w, 3), np.uint8)
    for i in range(n):
        cy, cx = rng.uniform(0.2, 0.8) * h, rng.uniform(0.2, 0.8) * w
        blob = np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * (0.1 * h) ** 2))
        out[i, ..., 0] = 60 + 150 * blob
        out[i, ..., 1] = 40 + 100 * xx / w
        out[i, ..., 2] = 90 + 80 * yy / h
    return out


def test_tokens_decode_back_to_frames_of_the_input_size():
    ae = ConvAutoencoder(ConvAEConfig(input_hw=(48, 64), latent_dim=8), "tactile")
    assert isinstance(ae, FrameEncoder) and isinstance(ae, FrameDecoder)
    frames = torch.from_numpy(_frames(3))
    tokens = ae.encode(frames)
    assert tokens.shape == (3, 3 * 4, 8)  # 48x64 / 16 -> a 3x4 grid
    assert ae.decode(tokens).shape == (3, 48, 64, 3)


def test_training_lowers_the_reconstruction_error_and_changes_the_identity(tmp_path):
    torch.manual_seed(0)
    ae = ConvAutoencoder(ConvAEConfig(input_hw=(48, 64), latent_dim=8), "scene")
    before = ae.identity
    frames = _frames(32)
    history = train_autoencoder(ae, frames, steps=150, batch_size=16, lr=3e-3)
    assert np.mean(history[-10:]) < 0.3 * np.mean(history[:3]), (history[:3], history[-10:])
    assert ae.identity != before and ae.identity.startswith("conv_ae:scene:")
    ae.save(tmp_path / "scene.pt")
    again = ConvAutoencoder.load(tmp_path / "scene.pt")
    assert again.identity == ae.identity
    x = torch.from_numpy(frames[:4])
    torch.testing.assert_close(again.encode(x), ae.encode(x))


def test_bad_settings_and_missing_weights_are_clear(tmp_path):
    with pytest.raises(VtwmError, match="divisible by 2\\*\\*levels = 16"):
        ConvAEConfig(input_hw=(50, 64))
    with pytest.raises(WeightsNotFound, match="vtdata train-encoder"):
        ConvAutoencoder.load(tmp_path / "nope.pt")
