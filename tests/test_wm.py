"""The world model's predictor and training loop: shapes, causality, overfitting, exact resume."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from vtwm.data import LatentEpisodes
from vtwm.diagnostics import imagination_report
from vtwm.model import PRESETS, ConfigError, WorldModel, preset
from vtwm.train import TrainConfig, Trainer, get_lr


def untrained(cfg) -> WorldModel:
    """A fresh model whose output heads are drawn like its other layers (a delta model's heads start at
    zero, so its predictions would not depend on its inputs at all)."""
    model = WorldModel(cfg)
    with torch.no_grad():
        for head in (model.vision_out, getattr(model, "tactile_out", None)):
            if head is not None:
                head.weight.normal_(0.0, 0.02)
    return model.eval()


def _inputs(cfg, b=2, t=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    vision = torch.randn(b, t, cfg.vision_tokens, cfg.vision_dim, generator=g)
    actions = torch.randn(b, t, cfg.action_chunk, cfg.action_dim, generator=g)
    tactile = torch.randn(b, t, cfg.tactile_tokens, cfg.tactile_dim, generator=g) if cfg.use_tactile else None
    return vision, actions, tactile


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_predicts_next_latents_of_the_right_shape(name):
    cfg = preset(name)
    torch.manual_seed(0)
    model = untrained(cfg)
    vision, actions, tactile = _inputs(cfg, b=1, t=2)
    with torch.no_grad():
        pv, pt = model(vision, actions, tactile)
    assert pv.shape == vision.shape and pt.shape == tactile.shape
    assert torch.isfinite(pv).all() and torch.isfinite(pt).all()
    if name == "paper":  # sized like the paper's trained predictor
        assert 85e6 < model.num_params() < 105e6, model.num_params()


def test_predictions_are_causal_in_frames_and_actions():
    cfg = preset("tiny")
    torch.manual_seed(0)
    model = untrained(cfg)
    vision, actions, tactile = _inputs(cfg, t=6)
    with torch.no_grad():
        base_v, base_t = model(vision, actions, tactile)
        for k in (2, 4):
            v2, a2, t2 = vision.clone(), actions.clone(), tactile.clone()
            v2[:, k] += 1.0
            a2[:, k] += 1.0
            t2[:, k] += 1.0
            pv, pt = model(v2, a2, t2)
            torch.testing.assert_close(pv[:, :k], base_v[:, :k])  # earlier predictions are unchanged
            torch.testing.assert_close(pt[:, :k], base_t[:, :k])
            assert (pv[:, k:] - base_v[:, k:]).abs().amax() > 1e-3  # later ones do change
            # the action taken at step k alone already changes the prediction of step k+1
            a3 = actions.clone()
            a3[:, k] += 1.0
            assert (model(vision, a3, tactile)[0][:, k] - base_v[:, k]).abs().amax() > 1e-4


def test_an_untrained_delta_model_copies_the_last_frame_and_a_direct_one_does_not():
    for delta in (True, False):
        cfg = preset("tiny", predict_delta=delta)
        torch.manual_seed(0)
        model = WorldModel(cfg).eval()
        model.set_normalization(
            {"vision": (torch.full((cfg.vision_dim,), 2.0), torch.full((cfg.vision_dim,), 3.0)),
             "action": (torch.zeros(cfg.action_dim), torch.full((cfg.action_dim,), 0.01))}
        )  # fmt: skip
        vision, actions, tactile = _inputs(cfg, t=3)
        with torch.no_grad():
            pv, pt = model(vision, actions, tactile)
        assert torch.allclose(pv, vision, atol=1e-6) == delta
        assert torch.allclose(pt, tactile, atol=1e-6) == delta


def test_inputs_are_standardized_with_the_training_statistics():
    """Scaling the actions and their statistics together leaves every prediction unchanged."""
    cfg = preset("tiny")
    torch.manual_seed(0)
    model = untrained(cfg)
    vision, actions, tactile = _inputs(cfg, t=3)
    stats = {"action": (torch.zeros(8), torch.full((8,), 0.004))}
    model.set_normalization(stats)
    with torch.no_grad():
        small = model(vision, actions * 0.004, tactile)[0]
        model.set_normalization({"action": (torch.zeros(8), torch.ones(8))})
        unit = model(vision, actions, tactile)[0]
    torch.testing.assert_close(small, unit, atol=1e-5, rtol=1e-5)
    const = {"action": (torch.full((8,), 0.35), torch.zeros(8))}  # a command that never varies keeps scale 1
    model.set_normalization(const)
    assert torch.equal(model.action_scale, torch.ones(8)) and torch.equal(model.action_shift, torch.full((8,), 0.35))


def test_vision_only_model_has_no_tactile_inputs_or_heads():
    cfg = preset("tiny", use_tactile=False)
    model = WorldModel(cfg)
    names = [n for n, _ in model.named_parameters()]
    assert not any("tactile" in n for n in names)
    vision, actions, _ = _inputs(cfg)
    pv, pt = model(vision, actions)
    assert pt is None and pv.shape == vision.shape
    with pytest.raises(ConfigError, match="no tactile"):
        model(vision, actions, torch.zeros(2, 4, 16, 16))
    assert model.num_params() < WorldModel(preset("tiny")).num_params()


def test_batched_rollout_matches_step_by_step_prediction():
    cfg = preset("tiny", context=5)
    torch.manual_seed(0)
    model = untrained(cfg)
    vision, _, tactile = _inputs(cfg, b=1, t=3)
    k, horizon = 4, 4
    actions = torch.randn(k, 3 - 1 + horizon, cfg.action_chunk, cfg.action_dim)
    rv, rt = model.rollout(vision[0], actions, tactile[0])
    assert rv.shape == (k, horizon, cfg.vision_tokens, cfg.vision_dim)
    assert rt.shape == (k, horizon, cfg.tactile_tokens, cfg.tactile_dim)
    for j in (0, 3):  # one candidate at a time, feeding predictions back by hand (context window of 5)
        vis, tac = vision[0].clone(), tactile[0].clone()
        for h in range(horizon):
            n = vis.shape[0]
            lo = max(0, n - cfg.context)
            with torch.no_grad():
                pv, pt = model(vis[None, lo:], actions[j : j + 1, lo:n], tac[None, lo:])
            torch.testing.assert_close(rv[j, h], pv[0, -1], atol=1e-5, rtol=1e-5)
            vis, tac = torch.cat([vis, pv[0, -1:]]), torch.cat([tac, pt[0, -1:]])
    assert not torch.allclose(rv[0], rv[3])  # different actions, different futures


@pytest.mark.parametrize("use_tactile", [True, False])
def test_cached_rollout_equals_the_exact_one_within_the_context(use_tactile):
    cfg = preset("tiny", context=6, use_tactile=use_tactile)
    torch.manual_seed(0)
    model = untrained(cfg)
    with torch.no_grad():  # trained-size weights: with the init's 0.02, attention is nearly uniform and hides errors
        for p in model.parameters():
            p.normal_(0.0, 0.3)
    vision, _, tactile = _inputs(cfg, b=1, t=2)
    tac = tactile[0] if use_tactile else None
    actions = torch.randn(3, 2 - 1 + 5, cfg.action_chunk, cfg.action_dim)  # 2 + 5 - 1 = 6 frames: fits
    exact = model.rollout(vision[0], actions, tac)
    fast = model.rollout(vision[0], actions, tac, cached=True)
    torch.testing.assert_close(fast[0], exact[0], atol=1e-5, rtol=1e-4)
    if use_tactile:
        torch.testing.assert_close(fast[1], exact[1], atol=1e-5, rtol=1e-4)
    # beyond the context the cache slides: the steps that still fit stay exact, and every step equals
    # one pass over the whole imagined sequence in which each step sees the last `context` steps
    longer = torch.randn(3, 2 - 1 + 9, cfg.action_chunk, cfg.action_dim)
    exact = model.rollout(vision[0], longer, tac)
    fast = model.rollout(vision[0], longer, tac, cached=True)
    torch.testing.assert_close(fast[0][:, :5], exact[0][:, :5], atol=1e-5, rtol=1e-4)
    seq_v = torch.cat([vision.expand(3, -1, -1, -1), fast[0][:, :-1]], dim=1)  # (K, 10, Sv, Dv)
    seq_t = torch.cat([tactile.expand(3, -1, -1, -1), fast[1][:, :-1]], dim=1) if use_tactile else None
    with torch.no_grad():
        pv, pt = model(seq_v, longer, seq_t, window=cfg.context)
    torch.testing.assert_close(pv[:, 1:], fast[0], atol=1e-5, rtol=1e-4)
    if use_tactile:
        torch.testing.assert_close(pt[:, 1:], fast[1], atol=1e-5, rtol=1e-4)


def test_one_step_attention_over_its_ring_buffer_equals_windowed_causal_attention():
    from vtwm.attention import Attention

    torch.manual_seed(0)
    att = Attention(16, 2, 0.0).eval()
    x = torch.randn(5, 12, 16)  # (N, T, W)
    keep = 4
    lag = torch.arange(12)[:, None] - torch.arange(12)[None]
    with torch.no_grad():
        full = att(x, mask=(lag >= 0) & (lag < keep))  # each position sees the last `keep`, itself included
        projections = att.step_projections(12)  # RoPE and the score scale folded into the projection
        cache, steps = None, []
        for t in range(12):
            y, cache = att.step(x[:, t : t + 1], cache, t, keep, projections)
            steps.append(y)
        assert cache[0].shape == (keep, 5, 2, 8)  # (L, N, H, Dh): the ring buffer never grows
        torch.testing.assert_close(torch.cat(steps, dim=1), full, atol=1e-5, rtol=1e-4)
        y, _ = att.step(x[:, :1], None, 0, keep)  # projections computed on demand
        torch.testing.assert_close(y, full[:, :1], atol=1e-5, rtol=1e-4)


def test_learning_rate_warms_up_then_decays_to_the_floor():
    cfg = TrainConfig(steps=100, warmup=10, lr=1e-3, min_lr=1e-5)
    lrs = [get_lr(s, cfg) for s in range(101)]
    assert lrs[0] < lrs[5] < lrs[9] == pytest.approx(1e-3)
    assert all(a >= b for a, b in itertools.pairwise(lrs[10:]))
    assert lrs[100] == pytest.approx(1e-5)


def _episode(t=40, seed=0):
    """Synthetic latents with action-driven vision dynamics and touch that follows vision."""
    rng = np.random.default_rng(seed)
    actions = rng.normal(0, 1, (t, 5, 8)).astype(np.float32)
    v = np.zeros((t, 4, 16), np.float32)
    tac = np.zeros((t, 4, 16), np.float32)
    v[0], tac[0] = rng.normal(0, 1, (4, 16)), rng.normal(0, 1, (4, 16))
    w = rng.normal(0, 0.3, (8, 16)).astype(np.float32)
    for k in range(t - 1):
        v[k + 1] = 0.9 * v[k] + actions[k].mean(0) @ w
        tac[k + 1] = 0.8 * tac[k] + 0.5 * np.tanh(v[k])
    return v, actions, tac


def _small(**kw):
    return preset("tiny", vision_tokens=4, tactile_tokens=4, context=6, **kw)


def test_tiny_model_overfits_one_episode(tmp_path):
    v, a, t = _episode()
    data = LatentEpisodes([v], [a], [t], "synthetic")
    cfg = TrainConfig(steps=400, batch_size=4, lr=1e-2, warmup=10, horizon=2, val_fraction=0.0, save_every=10_000)
    rows = Trainer(data, _small(), cfg, tmp_path).fit(progress=False)
    first, last = rows[0]["loss"], np.mean([r["loss"] for r in rows[-10:]])
    assert first / last >= 10, (first, last)
    assert {"tf_vision", "tf_tactile", "sample_vision", "sample_tactile"} <= set(rows[-1])
    assert (tmp_path / "ckpt.pt").exists() and len((tmp_path / "log.jsonl").read_text().splitlines()) == 400


def test_resume_reproduces_the_next_loss(tmp_path):
    episodes = [_episode(seed=s) for s in range(4)]
    data = LatentEpisodes([e[0] for e in episodes], [e[1] for e in episodes], [e[2] for e in episodes], "synthetic")
    cfg = TrainConfig(steps=12, batch_size=2, warmup=2, horizon=2, val_fraction=0.25, eval_every=6, save_every=6)
    full = Trainer(data, _small(), cfg, tmp_path / "full").fit(progress=False)
    Trainer(data, _small(), cfg, tmp_path / "part").fit(progress=False, stop_at=6)  # interrupted at step 6
    resumed = Trainer(data, _small(), cfg, tmp_path / "part")
    resumed.load(tmp_path / "part" / "ckpt.pt")
    assert resumed.step == 6
    rows = resumed.fit(progress=False)
    assert rows[0]["loss"] == full[6]["loss"] and rows[-1]["loss"] == full[-1]["loss"]
    assert "val_tf_tactile" in full[5] and "val_tf_vision" in full[5]  # validation per modality
    other = LatentEpisodes(data.vision, data.actions, data.tactile, "another-encoder")
    with pytest.raises(ConfigError, match="another-encoder"):
        Trainer(other, _small(), cfg, tmp_path / "x").load(tmp_path / "part" / "ckpt.pt")


def test_bad_settings_name_what_is_valid():
    with pytest.raises(ConfigError, match="Available presets: paper, tiny"):
        preset("huge")
    with pytest.raises(ConfigError, match="Valid keys"):
        preset("tiny", widht=3)
    with pytest.raises(ConfigError, match="heads"):
        preset("tiny", width=30, heads=4)
    with pytest.raises(ConfigError, match="warmup"):
        TrainConfig(steps=10, warmup=10)


def _ddp_worker(rank, world, port, out, result):
    import os

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE=str(world), RANK=str(rank))
    torch.set_num_threads(1)
    episodes = [_episode(seed=s) for s in range(4)]
    data = LatentEpisodes([e[0] for e in episodes], [e[1] for e in episodes], [e[2] for e in episodes], "synthetic")
    cfg = TrainConfig(steps=3, batch_size=2, warmup=1, horizon=2, val_fraction=0.0, save_every=3)
    trainer = Trainer(data, _small(), cfg, out)
    trainer.fit(progress=False)
    result[rank] = torch.cat([p.detach().flatten() for p in trainer.model.parameters()]).numpy()
    torch.distributed.destroy_process_group()


@pytest.mark.slow
def test_ddp_processes_stay_in_sync_and_one_writes(tmp_path):
    import socket

    import torch.multiprocessing as mp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    manager = mp.Manager()
    result = manager.dict()
    mp.spawn(_ddp_worker, args=(2, port, tmp_path, result), nprocs=2, join=True)
    np.testing.assert_array_equal(result[0], result[1])  # gradients were averaged: same weights everywhere
    assert len((tmp_path / "log.jsonl").read_text().splitlines()) == 3  # rank 0 alone logs


def _frame_episodes(n=3, t=30, seed=0):
    """Latent episodes with tactile frames: a bright blob whose position follows the actions, per sensor."""
    rng = np.random.default_rng(seed)
    out = LatentEpisodes([], [], [], "synthetic")
    yy, xx = np.mgrid[0:16, 0:16]
    for _ in range(n):
        actions = rng.normal(0, 1, (t, 5, 8)).astype(np.float32)
        pos = np.cumsum(actions[:, :, :2].mean(1), axis=0) * 2 + 8  # (T, 2) blob centre [px]
        blob = np.exp(-((yy - pos[:, :1, None]) ** 2 + (xx - pos[:, 1:, None]) ** 2) / 8.0)  # (T, 16, 16)
        frames = (np.stack([blob] * 2, axis=1)[..., None] * np.array([200, 120, 60])).astype(np.uint8)
        out.vision.append(rng.normal(0, 1, (t, 4, 16)).astype(np.float32))
        out.actions.append(actions)
        out.tactile.append(np.zeros((t, 2 * 4, 8), np.float32))  # unused: the encoder makes them
        out.tactile_frames.append(frames)  # (T, F=2, 16, 16, 3)
    return out


def _tactile_ae(frames):
    """A small tactile autoencoder pretrained on ``frames`` (what train-encoder gives before fine-tuning)."""
    from vtwm.encoders import ConvAEConfig, ConvAutoencoder, train_autoencoder

    torch.manual_seed(1)
    ae = ConvAutoencoder(ConvAEConfig(input_hw=(16, 16), latent_dim=8, base=8, levels=2), "tactile")
    train_autoencoder(ae, frames.reshape(-1, 16, 16, 3), steps=60, seed=1)
    return ae


def test_fine_tuned_tactile_encoder_trains_with_the_predictor_and_resumes_exactly(tmp_path):
    data = _frame_episodes()
    mcfg = preset("tiny", vision_tokens=4, tactile_tokens=2 * 16, tactile_dim=8, context=6)
    cfg = TrainConfig(
        steps=40, batch_size=2, warmup=2, horizon=2, val_fraction=0.34, eval_every=20, save_every=20,
        finetune_tactile=True, tactile_lr_scale=1.0, target_momentum=0.9, lr=3e-3,
    )  # fmt: skip
    pretrain = np.concatenate(data.tactile_frames)
    ae = _tactile_ae(pretrain)
    before = {k: v.clone() for k, v in ae.state_dict().items()}
    frames = torch.from_numpy(np.stack(data.tactile_frames[0][:10]))[None]  # (1, 10, F, H, W, 3)
    spread0 = float(_latent_spread(ae, frames))
    trainer = Trainer(data, mcfg, cfg, tmp_path / "full", tactile_encoders=[ae, ae])
    full = trainer.fit(progress=False)
    assert all(np.isfinite(r["loss"]) for r in full) and "val_tf_tactile" in full[19]
    moved = max(float((ae.state_dict()[k] - v).abs().max()) for k, v in before.items() if "encoder" in k)
    assert moved > 1e-3  # the encoder itself was trained
    online, target = trainer.finetuner.online, trainer.finetuner.target
    lag = max(
        float((a - b).detach().abs().max()) for a, b in zip(online.parameters(), target.parameters(), strict=True)
    )
    assert lag > 0  # the target trails the online weights
    assert float(_latent_spread(ae, frames)) > 0.2 * spread0  # latents still tell frames apart
    # an interrupted run resumes to the same losses, encoder included
    part = Trainer(data, mcfg, cfg, tmp_path / "part", tactile_encoders=[_tactile_ae(pretrain)] * 2)
    part.fit(progress=False, stop_at=20)
    resumed = Trainer(data, mcfg, cfg, tmp_path / "part", tactile_encoders=[_tactile_ae(pretrain)] * 2)
    resumed.load(tmp_path / "part" / "ckpt.pt")
    rows = resumed.fit(progress=False)
    assert rows[0]["loss"] == full[20]["loss"] and rows[-1]["loss"] == full[-1]["loss"]
    frozen = TrainConfig(steps=40, batch_size=2, warmup=2, horizon=2)
    with pytest.raises(ConfigError, match="finetune_tactile"):
        Trainer(data, mcfg, frozen, tmp_path / "x").load(tmp_path / "part" / "ckpt.pt")
    with pytest.raises(ConfigError, match="tactile frames"):
        Trainer(LatentEpisodes(data.vision, data.actions, data.tactile), mcfg, cfg, tmp_path / "y", [ae, ae])


def _latent_spread(ae, frames):
    """Spread of the encoder's latents over a clip: mean per-token std across frames."""
    with torch.no_grad():
        z = ae.encode(frames[0, :, 0])  # (T, S, D)
    return z.std(0).mean()


def test_concatenated_datasets_keep_their_episodes_apart_and_need_one_encoder():
    def part(n: int, identity: str, length: int = 4) -> LatentEpisodes:
        return LatentEpisodes(
            vision=[np.full((length, 2, 3), float(i), np.float32) for i in range(n)],
            actions=[np.zeros((length, 5, 8), np.float32)] * n,
            identity=identity,
            groups=[i // 2 for i in range(n)],  # two 6 Hz phases per recorded episode
            frames=[np.arange(length) + 10 * i for i in range(n)],
        )

    both = LatentEpisodes.concat([part(4, "enc"), part(6, "enc")])
    assert len(both) == 10 and both.sources == [0] * 4 + [1] * 6
    assert both.groups == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]  # the second dataset's episodes are new groups
    assert both.of_source(list(range(10)), 1) == list(range(4, 10))
    train, val = both.split(0.4, seed=0)
    assert {both.groups[e] for e in train}.isdisjoint({both.groups[e] for e in val})  # an episode stays whole
    with pytest.raises(ConfigError, match=r"different encoders.*train-encoder DIR1 DIR2"):
        LatentEpisodes.concat([part(2, "enc"), part(2, "other")])


def _action_driven(seed=0, episodes=6, steps=20):
    """Latent episodes whose next frame is the current one moved by the actions (and nothing else)."""
    rng = np.random.default_rng(seed)
    mix = rng.normal(0, 1, (8, 4 * 4)).astype(np.float32)
    vision, actions = [], []
    for _ in range(episodes):
        a = (rng.normal(0, 0.004, (steps, 5, 8))).astype(np.float32)  # millimetre-sized, like the data
        v = [rng.normal(0, 1, (4, 4)).astype(np.float32)]
        for t in range(steps - 1):
            v.append(v[-1] + (a[t].sum(0) @ mix).reshape(4, 4) * 60.0)
        vision.append(np.stack(v))
        actions.append(a)
    return LatentEpisodes(vision=vision, actions=actions, identity="toy")


def _touch_driven(seed=0, episodes=8, steps=16):
    """Latent episodes whose frames drift along a direction that only the fingertips carry (the
    tactile latents hold it; the first frame and the actions say nothing of it)."""
    rng = np.random.default_rng(seed)
    vision, actions, tactile = [], [], []
    for _ in range(episodes):
        drift = rng.normal(0, 1, (4, 4)).astype(np.float32)
        start = rng.normal(0, 1, (4, 4)).astype(np.float32)
        vision.append(np.stack([start + 0.5 * t * drift for t in range(steps)]))
        actions.append(rng.normal(0, 0.004, (steps, 5, 8)).astype(np.float32))
        tactile.append(np.repeat(drift.reshape(1, 1, 16), steps, axis=0))  # (T, St=1, Dt=16)
    return LatentEpisodes(vision=vision, actions=actions, tactile=tactile, identity="toy")


def test_per_token_statistics_remove_each_tokens_rest():
    data = _touch_driven()
    x = np.concatenate(data.tactile)  # (N, St, Dt)
    stats = data.statistics([], per_token=("tactile",))
    mean, std = stats["tactile"]
    np.testing.assert_allclose(mean.numpy(), x.mean(0), rtol=1e-5, atol=1e-6)
    spread = np.sqrt(((x - x.mean(0)) ** 2).mean(axis=(0, 1)))  # each channel's spread about the tokens' means
    np.testing.assert_allclose(std.numpy(), np.broadcast_to(spread, mean.shape), rtol=1e-4)
    assert stats["vision"][0].shape == (4,)  # the others per channel
    cfg = preset("tiny", vision_tokens=4, vision_dim=4, tactile_tokens=1, tactile_dim=16, token_norm=("tactile",))
    WorldModel(cfg).set_normalization(stats)
    with pytest.raises(
        ConfigError, match=r"tactile statistics of shape \(16,\); this model standardizes it per token: \(1, 16\)"
    ):
        WorldModel(cfg).set_normalization(data.statistics([]))
    with pytest.raises(ConfigError, match="each of vision at most once"):
        preset("tiny", use_tactile=False, token_norm=("tactile",))
    with pytest.raises(ConfigError, match="each of vision, tactile at most once"):
        preset("tiny", token_norm=("touch",))


@pytest.mark.slow
def test_per_token_norm_lets_a_model_feel_a_small_contact_on_a_large_rest(tmp_path):
    """Touch as the tactile encoders give it: a large fixed pattern per token (the sensor at rest)
    with a small change on contact. Standardized per channel the change is a few per cent of the
    input and the model learns to ignore it; per token it is the input, and the model feels it."""
    base = _touch_driven(episodes=12)
    rest = np.random.default_rng(1).normal(0, 1, (4, 16)).astype(np.float32)  # (St=4, Dt)
    tactile = [rest[None] + 0.03 * np.repeat(t, 4, axis=1) for t in base.tactile]  # (T, 4, 16)
    data = LatentEpisodes(vision=base.vision, actions=base.actions, tactile=tactile, identity="toy")
    entries = list(range(len(data)))
    felt = {}
    for norm in ((), ("tactile",)):
        cfg = preset("tiny", vision_tokens=4, vision_dim=4, tactile_tokens=4, tactile_dim=16, context=4,
                     token_norm=norm)  # fmt: skip
        train = TrainConfig(steps=400, batch_size=8, lr=3e-3, warmup=10, horizon=1, val_fraction=0.0, save_every=10_000)
        trainer = Trainer(data, cfg, train, tmp_path / "-".join(("run", *norm)))
        trainer.fit(progress=False)
        report = imagination_report(trainer.model, data, entries, horizons=(1,), samples=16)
        felt[norm] = report["horizons"]["1"]
    assert felt[("tactile",)]["touch_sensitivity"] > 0.33
    assert felt[("tactile",)]["touch_sensitivity"] > 2 * felt[()]["touch_sensitivity"]
    assert felt[("tactile",)]["l1"] < felt[()]["l1"]


def test_touch_sensitivity_tells_whether_a_model_feels(tmp_path):
    data = _touch_driven()
    entries = list(range(len(data)))
    cfg = preset("tiny", vision_tokens=4, vision_dim=4, tactile_tokens=1, tactile_dim=16, context=4)
    report = imagination_report(WorldModel(cfg), data, entries, horizons=(1, 3), samples=16)
    for row in report["horizons"].values():  # untrained: copy-last, whatever it feels
        assert row["touch_sensitivity"] < 1e-6
    train = TrainConfig(steps=400, batch_size=8, lr=3e-3, warmup=10, horizon=1, val_fraction=0.0, save_every=10_000)
    trainer = Trainer(data, cfg, train, tmp_path / "run")
    trainer.fit(progress=False)
    report = imagination_report(trainer.model, data, entries, horizons=(1, 3), samples=16)
    for row in report["horizons"].values():  # the drift is known only by touch: shuffling it moves the future
        assert row["l1"] < 0.8 * row["copy_last_l1"]
        assert row["touch_sensitivity"] > 0.33
    blind = preset("tiny", vision_tokens=4, vision_dim=4, use_tactile=False, context=4)
    report = imagination_report(WorldModel(blind), data, entries, horizons=(1,), samples=16)
    assert "touch_sensitivity" not in report["horizons"]["1"]  # nothing to feel with


def test_diagnostics_tell_copy_last_from_a_model_that_uses_its_actions(tmp_path):
    data = _action_driven()
    cfg = preset("tiny", vision_tokens=4, vision_dim=4, use_tactile=False, context=4)
    fresh = WorldModel(cfg)
    report = imagination_report(fresh, data, list(range(len(data))), horizons=(1, 3), samples=16)
    for row in report["horizons"].values():  # an untrained delta model is copy-last and ignores its actions
        assert row["l1"] == pytest.approx(row["copy_last_l1"], rel=1e-5) and row["action_sensitivity"] < 1e-6
    train = TrainConfig(steps=600, batch_size=8, lr=3e-3, warmup=10, horizon=1, val_fraction=0.0, save_every=10_000)
    trainer = Trainer(data, cfg, train, tmp_path / "run")
    trainer.fit(progress=False)
    report = imagination_report(trainer.model, data, list(range(len(data))), horizons=(1, 3), samples=16)
    for row in report["horizons"].values():
        assert row["l1"] < 0.8 * row["copy_last_l1"]
        assert row["action_sensitivity"] > 0.33
