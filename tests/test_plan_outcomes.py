"""Planner outcomes (vtwm.plan_outcomes): the differentiable imagined last frame, the ranking loss, the
file, and training on them."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from vtwm.data import LatentEpisodes
from vtwm.model import WorldModel, preset
from vtwm.plan_outcomes import PlanOutcomes, PlanOutcomesError, plan_losses, rank_loss
from vtwm.train import TrainConfig, Trainer

W = np.random.default_rng(7).normal(0, 0.3, (8, 16)).astype(np.float32)  # the synthetic dynamics' action map


def _step(v: np.ndarray, tac: np.ndarray, chunk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return 0.9 * v + chunk.mean(0) @ W, 0.8 * tac + 0.5 * np.tanh(v)


def _episode(seed: int, t: int = 30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    actions = rng.normal(0, 1, (t, 5, 8)).astype(np.float32)
    v, tac = np.zeros((t, 4, 16), np.float32), np.zeros((t, 4, 16), np.float32)
    v[0], tac[0] = rng.normal(0, 1, (4, 16)), rng.normal(0, 1, (4, 16))
    for k in range(t - 1):
        v[k + 1], tac[k + 1] = _step(v[k], tac[k], actions[k])
    return v, actions, tac


def _outcomes(records: int = 12, candidates: int = 10, horizon: int = 4, identity: str = "synthetic") -> PlanOutcomes:
    """From random start states, nearby candidates (one mean plan plus small noise), run exactly."""
    rng = np.random.default_rng(1)
    vision, tactile, actions, finals, goals = [], [], [], [], []
    for _ in range(records):
        v0, t0 = rng.normal(0, 1, (4, 16)).astype(np.float32), rng.normal(0, 1, (4, 16)).astype(np.float32)
        mean = rng.normal(0, 1, (horizon, 5, 8))
        plans = (mean + 0.5 * rng.normal(0, 1, (candidates, horizon, 5, 8))).astype(np.float32)
        ends = []
        for plan in plans:
            v, t = v0, t0
            for chunk in plan:
                v, t = _step(v, t, chunk)
            ends.append(v)
        vision.append(v0), tactile.append(t0), actions.append(plans), finals.append(np.stack(ends))
        goals.append(ends[0] + rng.normal(0, 0.3, (4, 16)))
    as_t = lambda x: torch.tensor(np.stack(x), dtype=torch.float32)  # noqa: E731
    seeds = torch.arange(records) // 2  # two start states per trial seed
    return PlanOutcomes(as_t(vision), as_t(tactile), as_t(actions), as_t(finals), as_t(goals), seeds, identity)


def _small() -> object:
    return preset("tiny", vision_tokens=4, tactile_tokens=4, context=6)


def test_the_imagined_last_frame_is_the_planners_rollout_with_gradients():
    torch.manual_seed(0)
    model = WorldModel(_small())
    with torch.no_grad():
        model.vision_out.weight.normal_(0, 0.02)  # a delta model's heads start at zero
    vision, tactile = torch.randn(1, 4, 16), torch.randn(1, 4, 16)
    for horizon in (3, 9):  # within the context, and past it (the sliding window)
        actions = torch.randn(5, horizon, 5, 8)
        rolled, _ = model.rollout(vision, actions, tactile, cached=True)  # (K, H, Sv, Dv), no gradients
        last = model.imagine(vision[None].expand(5, -1, -1, -1), actions, tactile[None].expand(5, -1, -1, -1))[0][:, -1]
        torch.testing.assert_close(last, rolled[:, -1])
        assert last.requires_grad
        grad = torch.autograd.grad(last.sum(), model.action_in.weight)[0]
        assert grad.abs().sum() > 0  # the loss reaches the action embedding through every step


def test_the_ranking_loss_rewards_the_true_order():
    true = torch.tensor([[1.0, 2.0, 3.0, 4.0]])
    assert float(rank_loss(torch.zeros(1, 4), true)) == pytest.approx(math.log(2))  # no opinion
    right, wrong = float(rank_loss(true * 10, true)), float(rank_loss(-true * 10, true))
    assert right < 0.01 < math.log(2) < wrong
    assert float(rank_loss(true, true)) < float(rank_loss(true.flip(1), true))  # reversed pairs cost more


def test_the_file_round_trips_and_refuses_what_does_not_fit(tmp_path):
    plans = _outcomes()
    plans.save(tmp_path / "a.pt")
    back = PlanOutcomes.load([tmp_path / "a.pt", tmp_path / "a.pt"])
    assert len(back) == 2 * len(plans) and back.identity == "synthetic" and back.tactile is not None
    torch.testing.assert_close(back.final[: len(plans)], plans.final)
    train, val = plans.split(0.34, seed=0)
    assert val and set(train).isdisjoint(val)
    assert {int(plans.seeds[i]) for i in train}.isdisjoint({int(plans.seeds[i]) for i in val})  # whole seeds
    _outcomes(identity="other").save(tmp_path / "b.pt")
    with pytest.raises(PlanOutcomesError, match="other"):
        PlanOutcomes.load([tmp_path / "a.pt", tmp_path / "b.pt"])
    _outcomes(horizon=3).save(tmp_path / "c.pt")
    with pytest.raises(PlanOutcomesError, match="candidates"):
        PlanOutcomes.load([tmp_path / "a.pt", tmp_path / "c.pt"])
    torch.save({"model": 1}, tmp_path / "d.pt")
    with pytest.raises(PlanOutcomesError, match="not a planner-outcome file"):
        PlanOutcomes.load([tmp_path / "d.pt"])
    with pytest.raises(PlanOutcomesError, match=r"final \(R, P, Sv, Dv\)"):
        PlanOutcomes(plans.vision, None, plans.actions, plans.final[:, :3], plans.goal, plans.seeds, "x")


def _trainer(path, plans, steps, records=0):
    episodes = [_episode(s) for s in range(3)]
    data = LatentEpisodes([e[0] for e in episodes], [e[1] for e in episodes], [e[2] for e in episodes], "synthetic")
    cfg = TrainConfig(steps=steps, batch_size=4, lr=3e-3, warmup=10, horizon=2, val_fraction=0.25,
                      eval_every=steps, save_every=10_000, plan_records=4, plan_candidates=6, plan_rank_weight=1.0)  # fmt: skip
    return Trainer(data, _small(), cfg, path, plans=plans), data, cfg


def test_training_on_planner_outcomes_fits_their_last_frames(tmp_path):
    plans = _outcomes(records=24)
    trainer, data, cfg = _trainer(tmp_path, plans, steps=100)
    assert trainer.plan_val and set(trainer.plan_val).isdisjoint(trainer.plan_train)
    before = trainer.validate()
    rows = trainer.fit(progress=False)
    assert {"plan_vision", "plan_rank", "val_plan_vision", "val_plan_rank"} <= set(rows[-1])
    assert rows[-1]["val_plan_vision"] < 0.85 * before["val_plan_vision"]  # held-out start states
    first, last = (np.mean([r["plan_rank"] for r in part]) for part in (rows[:10], rows[-10:]))
    assert last < first
    with pytest.raises(ValueError, match="encoded by other"):
        Trainer(data, _small(), cfg, tmp_path / "x", plans=_outcomes(identity="other"))
    unweighted = dataclasses.replace(cfg, plan_weight=0.0, plan_rank_weight=0.0)
    with pytest.raises(ValueError, match="plan_weight or plan_rank_weight"):
        Trainer(data, _small(), unweighted, tmp_path / "y", plans=plans)
    vision_only = preset("tiny", vision_tokens=4, tactile_tokens=4, context=6, use_tactile=False)
    bare = LatentEpisodes(data.vision, data.actions, None, "synthetic")
    v_trainer = Trainer(bare, vision_only, cfg, tmp_path / "v", plans=plans)
    parts = v_trainer._batch(v_trainer.train_eps, 0, 0)
    assert "plan_tactile" not in parts  # a vision-only model imagines from vision alone
    losses = plan_losses(WorldModel(vision_only), {k: v for k, v in parts.items() if k.startswith("plan_")})
    assert all(torch.isfinite(v) for v in losses.values())


@pytest.mark.slow
def test_planner_outcomes_make_held_out_candidates_imagined_and_ranked_better(tmp_path):
    plans = _outcomes(records=40)
    held_out = plans.split(0.25, seed=0)[1]
    scores = {}
    for name, given in (("with", plans), ("without", None)):
        trainer, _, _ = _trainer(tmp_path / name, given, steps=200)
        trainer.fit(progress=False)
        with torch.no_grad():
            batch = plans.batch(held_out, 16, 10, torch.Generator().manual_seed(0))
            scores[name] = {k: float(v) for k, v in plan_losses(trainer.model, batch).items()}
    assert scores["with"]["plan_vision"] < 0.85 * scores["without"]["plan_vision"], scores
    assert scores["with"]["plan_rank"] < scores["without"]["plan_rank"], scores
