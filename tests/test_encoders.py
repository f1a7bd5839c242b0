"""Frame encoders: the offline conv autoencoder's shapes, identity and training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vtwm.encoders import ConvAEConfig, ConvAutoencoder, FrameDecoder, FrameEncoder, resize_frames, train_autoencoder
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


@pytest.mark.parametrize("hw", [(48, 64), (128, 192), (96, 160)])  # down, up, unchanged
def test_frames_resized_ahead_reach_the_encoder_as_they_would_have(hw):
    """train-encoder keeps frames at the model's input size; the model then sees what resizing the
    camera's frames itself gives, to within the uint8 rounding."""
    ae = ConvAutoencoder(ConvAEConfig(input_hw=hw), "scene")
    frames = _frames(5, 96, 160)
    small = resize_frames(frames, hw, batch=2)
    assert small.shape == (5, *hw, 3) and small.dtype == np.uint8
    direct, ahead = ae._prepare(torch.from_numpy(frames)), ae._prepare(torch.from_numpy(small))
    assert float((direct - ahead).abs().max()) <= 0.5 / 255 + 1e-6
    if hw == (96, 160):
        assert small is frames  # nothing to do: no copy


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


def _arm_and_object(n, h=24, w=32, seed=0):
    """A big bright 'arm' placed anywhere and a small dark 'object' placed anywhere: frames and the
    object's position (the state that matters)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    frames = np.zeros((n, h, w, 3), np.uint8)
    states = rng.uniform(0.25, 0.75, (n, 2))
    for i in range(n):
        arm = rng.uniform(0.1, 0.9, 2) * (h, w)
        big = np.exp(-((yy - arm[0]) ** 2 + (xx - arm[1]) ** 2) / (2 * (0.25 * h) ** 2))
        cy, cx = states[i] * (h, w)
        small = np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * (0.06 * h) ** 2))
        frames[i] = (80 + 150 * big - 70 * small)[..., None].clip(0, 255)
    return frames, states


@pytest.mark.parametrize("metric_loss", ["linear", "rank"])
def test_the_metric_objective_makes_latent_distance_follow_the_state_that_matters(metric_loss):
    """On frames it was not trained on, latent L2 ranks pairs by the small object's displacement, not by
    the big distractor's, once trained with the distance-matching loss; plain reconstruction does not."""
    from vtdata.eval.encoders import spearman

    frames, states = _arm_and_object(512)
    unseen, unseen_states = _arm_and_object(32, seed=1)
    d_state = torch.pdist(torch.from_numpy(unseen_states)).numpy()
    rank = {}
    for name, extra in (
        ("pixels", {}),
        ("metric", {"states": states, "metric_weight": 1.0, "metric_loss": metric_loss}),
    ):
        torch.manual_seed(0)
        ae = ConvAutoencoder(ConvAEConfig(input_hw=(24, 32), latent_dim=8, levels=3), "scene")
        history = train_autoencoder(ae, frames, steps=500, batch_size=32, lr=3e-3, **extra)
        assert np.isfinite(history).all()
        with torch.no_grad():
            rank[name] = spearman(torch.pdist(ae.encode(torch.from_numpy(unseen)).flatten(1)).numpy(), d_state)
    assert rank["metric"] > 0.5 and rank["metric"] > rank["pixels"] + 0.3, rank


def test_the_ranking_and_log_losses_read_only_the_order_and_ratios_of_distances():
    from vtwm.encoders.conv_ae import triplet_ranking_loss

    g = torch.Generator().manual_seed(0)
    states = torch.rand((24, 6), generator=g)
    same_order = triplet_ranking_loss(3.0 * states, states)
    shuffled = triplet_ranking_loss(states[torch.randperm(24, generator=g)], states)
    assert same_order < 0.1 * shuffled  # latents ordered as the states are cost (almost) nothing
    assert torch.isclose(triplet_ranking_loss(10.0 * states, states), same_order)  # the latent scale is free
    ae = ConvAutoencoder(ConvAEConfig(input_hw=(24, 32), latent_dim=8, levels=3), "scene")
    frames = torch.from_numpy(_arm_and_object(8)[0])
    for loss in ("log",):  # state units do not matter either (beyond the 2 mm floor)
        metric = [ae.losses(frames, None, k * states[:8], loss)[1] for k in (1.0, 100.0)]
        torch.testing.assert_close(metric[0], metric[1], rtol=1e-3, atol=1e-5)
    with pytest.raises(VtwmError, match="Valid: linear, log, rank"):
        ae.losses(frames, None, states[:8], "cosine")


def test_with_groups_every_batch_compares_the_states_of_one_task_only(monkeypatch):
    frames, states = _arm_and_object(60)
    groups = np.repeat([0, 1, 2], [10, 20, 30])  # three tasks, their states tagged by the group in column 0
    tagged = np.concatenate([groups[:, None].astype(np.float32), states], axis=1)
    ae = ConvAutoencoder(ConvAEConfig(input_hw=(24, 32), latent_dim=4, levels=3), "scene")
    seen: list[set[int]] = []
    losses = ae.losses

    def spy(frames, weights, states, metric_loss):
        seen.append(set(states[:, 0].int().tolist()))
        return losses(frames, weights, states[:, 1:], metric_loss)

    monkeypatch.setattr(ae, "losses", spy)
    train_autoencoder(ae, frames, 40, batch_size=8, states=tagged, groups=groups)
    assert all(len(tasks) == 1 for tasks in seen)  # never two tasks in one batch
    counts = np.bincount([next(iter(t)) for t in seen], minlength=3)
    assert counts.min() > 0 and counts[2] > counts[0]  # each task drawn, in proportion to its frames
    seen.clear()
    train_autoencoder(ae, frames, 10, batch_size=16, states=tagged)  # without groups: mixed batches
    assert any(len(tasks) > 1 for tasks in seen)
    with pytest.raises(VtwmError, match="59 groups for 60 frames"):
        train_autoencoder(ae, frames, 1, states=tagged, groups=groups[:59])


def test_neighbour_batches_hold_each_frame_with_its_nearest_states_within_its_task(monkeypatch):
    """With neighbours, a batch is anchors plus frames from each anchor's nearest states (so the metric loss
    sees few-cm pairs, which random batches almost never hold), and still one task per batch."""
    from vtwm.encoders.conv_ae import NEIGHBOUR_POOL, nearest_states

    frames, states = _arm_and_object(1000, h=8, w=8)
    groups = np.repeat([0, 1], [400, 600])
    ae = ConvAutoencoder(ConvAEConfig(input_hw=(24, 32), latent_dim=4, levels=3), "scene")
    seen: list[torch.Tensor] = []
    losses = ae.losses

    def spy(frames, weights, batch_states, metric_loss):
        seen.append(batch_states.clone())
        return losses(frames, weights, batch_states, metric_loss)

    monkeypatch.setattr(ae, "losses", spy)
    tagged = np.concatenate([groups[:, None] * 10.0, states], axis=1).astype(np.float32)  # tasks 10 apart
    train_autoencoder(ae, frames, 30, batch_size=16, states=tagged, groups=groups, neighbours=3)
    pool = torch.cdist(torch.from_numpy(tagged), torch.from_numpy(tagged), compute_mode="donot_use_mm_for_euclid_dist")
    radius = pool.sort(dim=1).values[:, NEIGHBOUR_POOL]  # each frame's NEIGHBOUR_POOL-th nearest other state
    for batch in seen:
        assert len(batch) == 16 and len(set(batch[:, 0].tolist())) == 1  # 4 anchors x (1 + 3), one task
        for a in range(4):
            anchor = int((torch.from_numpy(tagged) - batch[a]).abs().sum(dim=1).argmin())  # exact: its own row
            d = torch.cdist(batch[a : a + 1], batch[4 + 3 * a : 7 + 3 * a])
            assert (d <= radius[anchor] + 1e-6).all()  # its neighbours

    def near_pairs(batch: torch.Tensor) -> int:  # pairs closer than a typical pool radius
        return int((torch.pdist(batch) < radius.median()).sum())

    near = [near_pairs(b) for b in seen]
    seen.clear()
    train_autoencoder(ae, frames, 30, batch_size=16, states=tagged, groups=groups)
    assert np.mean(near) >= 12 > 2 * np.mean([near_pairs(b) for b in seen])  # random batches: few
    # a group of one frame repeats itself; each frame's pool is within its group
    idx = nearest_states(torch.from_numpy(tagged), [torch.arange(0, 1), torch.arange(1, 1000)])
    assert (idx[0] == 0).all() and (idx[1:] >= 1).all()
    with pytest.raises(VtwmError, match="only with states"):
        train_autoencoder(ae, frames, 1, neighbours=3)
    with pytest.raises(VtwmError, match="cannot hold a frame and its 3 neighbours"):
        train_autoencoder(ae, frames, 1, batch_size=3, states=tagged, neighbours=3)


def test_bad_settings_and_missing_weights_are_clear(tmp_path):
    with pytest.raises(VtwmError, match="divisible by 2\\*\\*levels = 16"):
        ConvAEConfig(input_hw=(50, 64))
    from vtdata.errors import VtdataError
    from vtdata.eval.study_config import StudyConfig
    from vtdata.learning.encoders import EncoderTrainConfig

    # refused at the command's start, before a frame is read or a stage runs
    with pytest.raises(VtdataError, match=r"--scene-hw 50 70: .* \(such as 64 96 or 96 160\)"):
        StudyConfig(scene_hw=(50, 70))
    with pytest.raises(VtdataError, match="--tactile-hw takes a height and a width > 0"):
        EncoderTrainConfig([tmp_path], tactile_hw=(0, 64))
    with pytest.raises(VtdataError, match="only with --objective metric; got 3 with --objective objects"):
        EncoderTrainConfig([tmp_path], objective="objects", metric_neighbours=3)
    with pytest.raises(WeightsNotFound, match="vtdata train-encoder"):
        ConvAutoencoder.load(tmp_path / "nope.pt")


class _TinyCosmosEncoder(torch.nn.Module):
    """A random-weight stand-in with the Cosmos encoder's contract: [-1, 1] BCHW in, (latent,) out."""

    def __init__(self, compression: int):
        super().__init__()
        self.conv = torch.nn.Conv2d(3, 16, compression, stride=compression)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor]:
        return (self.conv(x),)


class _TinyCosmosDecoder(torch.nn.Module):
    def __init__(self, compression: int):
        super().__init__()
        self.up = torch.nn.ConvTranspose2d(16, 3, compression, stride=compression)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.up(z))


class _TinySparsh(torch.nn.Module):
    """Stand-in ViT contract: (B, 6, 224, 224) in, (B, 196, D) patch tokens out."""

    def __init__(self, dim: int = 32):
        super().__init__()
        self.patch = torch.nn.Conv2d(6, dim, 16, stride=16)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.patch(x).flatten(2).transpose(1, 2)


def test_cosmos_adapter_tokens_and_decoding_with_a_stand_in(tmp_path):
    from vtwm.encoders.cosmos import CosmosTokenizer

    torch.jit.script(_TinyCosmosEncoder(16)).save(str(tmp_path / "encoder.jit"))
    torch.jit.script(_TinyCosmosDecoder(16)).save(str(tmp_path / "decoder.jit"))
    tok = CosmosTokenizer(tmp_path, input_hw=(64, 96), compression=16)
    assert isinstance(tok, FrameEncoder)
    tokens = tok.encode(torch.from_numpy(_frames(2, 192, 320)))
    assert tokens.shape == (2, 4 * 6, 16)
    assert tok.decode(tokens).shape == (2, 64, 96, 3)
    assert tok.identity.startswith("cosmos:")
    with pytest.raises(VtwmError, match="multiples of the compression 16"):
        CosmosTokenizer(tmp_path, input_hw=(60, 96))


def test_sparsh_adapter_pairs_frames_and_subtracts_the_background(tmp_path):
    from vtwm.encoders.sparsh import SparshEncoder, frame_pairs

    torch.jit.script(_TinySparsh()).save(str(tmp_path / "sparsh.jit"))
    frames = _frames(10)
    background = frames[0]
    enc = SparshEncoder(tmp_path, background)
    pairs = frame_pairs(frames, gap=5)
    assert pairs.shape == (10, 2, 120, 160, 3)
    np.testing.assert_array_equal(pairs[7, 0], frames[2])
    x = enc.prepare(torch.from_numpy(pairs[:1]))
    assert x.shape == (1, 6, 224, 224) and float(x.abs().max()) == 0.0  # frame 0 minus its own background
    assert enc.encode(torch.from_numpy(pairs)).shape == (10, 196, 32)
    with pytest.raises(VtwmError, match="frame pairs"):
        enc.encode(torch.from_numpy(frames))


def test_pretrained_weights_missing_offline_say_so(tmp_path):
    from vtwm.encoders.cosmos import CosmosTokenizer
    from vtwm.encoders.sparsh import SparshEncoder

    with pytest.raises(WeightsNotFound, match="downloads are off"):
        CosmosTokenizer("nvidia/Cosmos-0.1-Tokenizer-CI16x16")
    with pytest.raises(WeightsNotFound, match=r"lacks sparsh\.jit"):
        SparshEncoder(tmp_path, np.zeros((120, 160, 3), np.uint8))


def test_sparsh_stand_in_fine_tunes_through_the_finetuner(tmp_path):
    """One TorchScript Sparsh shared by per-sensor encoders (own backgrounds); gradients reach it, the
    moving-average target is a separate copy that follows it."""
    from vtwm.encoders.finetune import TactileFinetuner
    from vtwm.encoders.sparsh import SparshEncoder, frame_pairs

    torch.jit.script(_TinySparsh(8)).save(str(tmp_path / "sparsh.jit"))
    frames = _frames(6)
    encoders = [SparshEncoder(tmp_path, frames[0]), SparshEncoder(tmp_path, frames[1])]
    encoders[1].model = encoders[0].model
    tuner = TactileFinetuner(encoders, momentum=0.5, pairs=True)
    pairs = torch.from_numpy(np.stack([frame_pairs(frames, 2)] * 2, axis=1))[None]  # (1, T, F, 2, H, W, 3)
    online, target = tuner(pairs)
    assert online.shape == target.shape == (1, 6, 2 * 196, 8)
    torch.testing.assert_close(online, target)  # the target starts as a copy
    online.square().mean().backward()
    grads = [p.grad for p in tuner.online.parameters()]
    assert all(g is not None and float(g.abs().sum()) > 0 for g in grads)
    assert all(p.grad is None for p in tuner.target.parameters())
    with torch.no_grad():
        for p in tuner.online.parameters():
            p.add_(1.0)
    tuner.update_target()
    for o, t in zip(tuner.online.parameters(), tuner.target.parameters(), strict=True):
        assert 0 < float((o - t).detach().abs().max()) < 1.0  # halfway there with momentum 0.5
    with pytest.raises(VtwmError, match="share one module"):
        TactileFinetuner([SparshEncoder(tmp_path, frames[0]), SparshEncoder(tmp_path, frames[1])])
