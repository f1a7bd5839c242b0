"""The CEM planner: finds known optima, maps plan units to dataset actions, plans through a model rollout."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vtwm.cem import (
    PLAN_DIM,
    ActionScale,
    CEMConfig,
    CEMError,
    cem,
    colored_noise,
    latent_goal_cost,
    latent_touch_goal_cost,
    quat_to_rotvec,
    rotvec_to_quat,
)


def test_cem_finds_the_minimum_of_a_quadratic():
    target = torch.tensor([[0.5, -1.2, 0.3], [1.5, 0.0, -0.7]])  # (H=2, dim=3), inside the bounds
    cfg = CEMConfig(population=64, iterations=25, horizon=2, elites=8, seed=3)
    result = cem(lambda x: ((x - target) ** 2).sum((1, 2)), 3, cfg)
    torch.testing.assert_close(result.actions, target, atol=0.05, rtol=0)
    assert result.history == sorted(result.history, reverse=True)  # the best seen never gets worse
    assert result.cost == pytest.approx(float(((result.actions - target) ** 2).sum()))


def test_cem_reaches_a_goal_through_toy_latent_dynamics():
    """z_{k+1} = A z_k + B a_k, cost = |z_H - goal|: the goal is reachable with actions in bounds."""
    g = torch.Generator().manual_seed(0)
    dim, horizon, latent = 3, 4, 6
    a_mat = torch.eye(latent) * 0.9
    b_mat = torch.randn(dim, latent, generator=g)
    z0 = torch.randn(latent, generator=g)
    true = torch.rand(horizon, dim, generator=g) * 2 - 1

    def rollout(actions):  # (P, H, dim) -> (P, latent)
        z = z0.expand(actions.shape[0], -1)
        for k in range(actions.shape[1]):
            z = z @ a_mat + actions[:, k] @ b_mat
        return z

    goal = rollout(true[None])[0]
    start = float((rollout(torch.zeros(1, horizon, dim))[0] - goal).norm())
    result = cem(lambda x: (rollout(x) - goal).norm(dim=1), dim, CEMConfig(horizon=horizon, iterations=20, seed=1))
    assert result.cost < 0.1 * start, (result.cost, start)


def test_colored_noise_keeps_unit_variance_and_smooths_the_steps_as_beta_grows():
    g = torch.Generator().manual_seed(0)
    white = colored_noise(0.0, (5, 12, 3), torch.Generator().manual_seed(4))
    torch.testing.assert_close(white, torch.randn((5, 12, 3), generator=torch.Generator().manual_seed(4)))
    lags, spreads = [], []
    for beta in (0.0, 1.0, 2.0):
        for steps in (12, 7):  # an even and an odd horizon (the Nyquist term)
            x = colored_noise(beta, (20000, steps, 3), g)
            assert x.shape == (20000, steps, 3) and x.dtype == torch.float32
            assert x.mean().abs() < 0.05
            torch.testing.assert_close(x.var(0), torch.ones(steps, 3), atol=0.06, rtol=0)  # every step, every dim
        lags.append(float((x[:, 1:] * x[:, :-1]).mean()))
        spreads.append(float(x.sum(1).std()))
    assert abs(lags[0]) < 0.03 and lags[0] < lags[1] < lags[2]
    assert spreads[0] == pytest.approx(7**0.5, rel=0.05) and spreads[0] < spreads[1] < spreads[2]


def test_colored_noise_reaches_a_far_sum_that_white_noise_stalls_before():
    """A goal only plans that keep one direction for the whole horizon reach (the sum over 12 steps at 2/3 of
    the bound on every axis, as push's approach needs its wrist rotation): with the default population and
    iterations, white noise stalls far from it and 1/f^2 noise gets there."""
    target = torch.tensor([16.0, -16.0, 16.0])

    def mean_cost(beta: float) -> float:
        costs = [cem(lambda x: (x.sum(1) - target).norm(dim=1), 3, CEMConfig(seed=s, noise_beta=beta)).cost
                 for s in range(6)]  # fmt: skip
        return sum(costs) / len(costs)

    white, smooth = mean_cost(0.0), mean_cost(2.0)
    assert white > 3.0 * smooth and smooth < 0.1 * float(target.norm()), (white, smooth)
    with pytest.raises(CEMError, match=r"noise_beta must be in \[0, 4\]"):
        CEMConfig(noise_beta=-1.0)


def test_plan_units_map_to_dataset_action_chunks():
    scale = ActionScale(np.array([0.01, 0.02, 0.005], np.float32), np.array([0.1, 0.1, 0.2], np.float32), chunk=5)
    plan = torch.tensor([[1.0, -2.0, 0.0, 0.0, 0.0, 1.0, 1.0], [0.0] * 6 + [-1.0]])
    chunks = scale.to_chunks(plan)  # (2, 5, 8)
    assert chunks.shape == (2, 5, 8)
    torch.testing.assert_close(chunks[0, :, :3].sum(0), torch.tensor([0.01, -0.04, 0.0]))
    rot = quat_to_rotvec(chunks[0, :, 3:7]).sum(0)
    torch.testing.assert_close(rot, torch.tensor([0.0, 0.0, 0.2]), atol=1e-6, rtol=0)
    torch.testing.assert_close(chunks[1, :, 3:7], torch.tensor([[1.0, 0, 0, 0]] * 5))  # no rotation
    assert float(chunks[0, 0, 7]) == 1.0 and float(chunks[1, 0, 7]) == 0.0  # closed, open
    v = torch.randn(50, 3)
    v = v / v.norm(dim=1, keepdim=True) * torch.linspace(0, 3.1, 50)[:, None]  # angles below pi
    torch.testing.assert_close(quat_to_rotvec(rotvec_to_quat(v)), v, atol=1e-5, rtol=1e-5)
    # fitted to recorded chunks, one unit is one std of the per-step motion
    rng = np.random.default_rng(0)
    rec = np.zeros((400, 5, 8), np.float32)
    rec[..., :3] = rng.normal(0, [0.002, 0.004, 0.001], (400, 5, 3))
    rec[..., 3] = 1.0
    fitted = ActionScale.from_chunks(rec)
    np.testing.assert_allclose(fitted.translation, np.sqrt(5) * np.array([0.002, 0.004, 0.001]), rtol=0.15)
    assert np.all(fitted.rotation == 1e-3)  # unused axes keep the floor
    assert ActionScale.from_dict(fitted.to_dict()).chunk == 5
    with pytest.raises(CEMError, match="7 entries"):
        scale.to_chunks(torch.zeros(2, 8))


def test_latent_goal_cost_plans_through_a_world_model_rollout():
    from vtwm.model import WorldModel, preset

    torch.manual_seed(0)
    cfg = preset("tiny", vision_tokens=4, tactile_tokens=4, predict_delta=False)  # untrained: its output must vary
    model = WorldModel(cfg).eval()
    vision, tactile = torch.randn(2, 4, cfg.vision_dim), torch.randn(2, 4, cfg.tactile_dim)
    past = torch.zeros(1, 5, 8)
    past[..., 3] = 1.0
    scale = ActionScale(np.full(3, 0.02, np.float32), np.full(3, 0.1, np.float32))
    calls = []

    def rollout(chunks):  # (P, H, 5, 8) -> (P, H, Sv, Dv), one batched rollout per call
        calls.append(chunks.shape[0])
        actions = torch.cat([past.expand(chunks.shape[0], -1, -1)[:, None], chunks], dim=1)
        return model.rollout(vision, actions, tactile)[0]

    target_plan = torch.zeros(3, PLAN_DIM)
    target_plan[:, 0] = 1.0
    goal = rollout(scale.to_chunks(target_plan)[None])[0, -1]
    calls.clear()
    result = cem(latent_goal_cost(rollout, goal, scale), PLAN_DIM, CEMConfig(horizon=3, iterations=4, seed=0))
    assert calls == [36] * 4  # P candidates in one batch per iteration
    assert np.isfinite(result.cost) and result.history[-1] == result.cost
    cost = latent_goal_cost(rollout, goal, scale)
    assert float(cost(target_plan[None])[0]) < 1e-6  # the goal came from this plan
    candidates = torch.randn(5, 3, PLAN_DIM, generator=torch.Generator().manual_seed(2))
    batched = cost(candidates)
    one_by_one = torch.cat([cost(c[None]) for c in candidates])
    torch.testing.assert_close(batched, one_by_one, atol=1e-6, rtol=1e-5)  # batched rollout == sequential


def test_bad_planner_settings_name_what_is_valid():
    with pytest.raises(CEMError, match="elites"):
        CEMConfig(population=4, elites=5)
    with pytest.raises(CEMError, match="horizon"):
        CEMConfig(horizon=0)
    with pytest.raises(CEMError, match=r"\(36,\)"):
        cem(lambda x: x.sum(), 2, CEMConfig())


def test_a_hand_command_the_data_never_change_is_held_by_plans():
    chunks = np.zeros((40, 5, 8), np.float32)
    chunks[..., :3] = np.random.default_rng(0).normal(0, 0.002, (40, 5, 3))
    chunks[..., 3] = 1.0
    chunks[..., 7] = 0.35  # push: the hook pose never changes
    scale = ActionScale.from_chunks(chunks)
    assert scale.hand == pytest.approx(0.35)
    plan = torch.zeros(3, 7)
    plan[:, 6] = torch.tensor([-1.0, 0.0, 1.0])
    assert torch.allclose(scale.to_chunks(plan)[..., 7], torch.tensor(0.35))
    assert ActionScale.from_dict(scale.to_dict()).hand == pytest.approx(0.35)
    chunks[::2, :, 7] = 1.0  # a grasping task: the plan decides
    free = ActionScale.from_chunks(chunks)
    assert free.hand is None and torch.allclose(free.to_chunks(plan)[:, 0, 7], torch.tensor([0.0, 0.5, 1.0]))


def test_hold_starts_the_search_at_the_hands_closure_and_zero_at_half():
    chunks = np.zeros((40, 5, 8), np.float32)
    chunks[..., :3] = np.random.default_rng(0).normal(0, 0.002, (40, 5, 3))
    chunks[..., 3] = 1.0
    chunks[::2, :, 7] = 1.0  # a grasping task: the plan's hand entry decides
    scale = ActionScale.from_chunks(chunks)
    flat = lambda x: torch.zeros(x.shape[0])  # noqa: E731  every plan costs the same: the search keeps its mean
    held = CEMConfig(population=64, iterations=3, horizon=4, elites=64, init_std=0.1, min_std=0.01, hand_init="hold")
    mean = held.initial_mean(PLAN_DIM, hand=1.0)
    assert (
        mean is not None
        and mean.shape == (4, PLAN_DIM)
        and torch.all(mean[:, 6] == 1.0)
        and torch.all(mean[:, :6] == 0)
    )
    result = cem(flat, PLAN_DIM, held, mean)
    hand = scale.to_chunks(result.mean)[..., 7]  # the commands the plans' mean gives the hand
    assert torch.all(hand > 0.9)  # a closed hand stays closed
    paper = CEMConfig(population=64, iterations=3, horizon=4, elites=64, init_std=0.1, min_std=0.01)
    assert paper.initial_mean(PLAN_DIM, hand=1.0) is None  # zero: hand command 0.5
    assert torch.allclose(scale.to_chunks(cem(flat, PLAN_DIM, paper).mean)[..., 7], torch.tensor(0.5), atol=0.1)
    with pytest.raises(CEMError, match="Valid: zero, hold, goal"):
        CEMConfig(hand_init="keep")
    with pytest.raises(CEMError, match=r"init_mean must have shape \(4, 7\)"):
        cem(flat, PLAN_DIM, held, torch.zeros(3, PLAN_DIM))


def test_a_constant_hand_is_one_value_per_plan_and_still_found():
    """--hand-constant: every candidate holds its hand entry over the horizon; the search still reaches
    an optimum whose hand is constant (and the other entries vary step to step)."""
    target = torch.tensor([[0.5, -1.2, 0.8], [1.5, 0.0, 0.8], [-0.4, 0.9, 0.8]])  # (H=3, dim=3): hand last
    seen = []

    def cost(x):
        seen.append(x.clone())
        return ((x - target) ** 2).sum((1, 2))

    cfg = CEMConfig(population=64, iterations=25, horizon=3, elites=8, seed=3, hand_constant=True)
    result = cem(cost, 3, cfg)
    torch.testing.assert_close(result.actions, target, atol=0.05, rtol=0)
    for x in seen:
        assert torch.all(x[..., -1] == x[:, :1, -1])  # (P, H): one hand value per candidate
        assert not torch.all(x[..., 0] == x[:, :1, 0])  # the motion still varies step to step
    per_step = []
    cem(lambda x: per_step.append(x) or ((x - target) ** 2).sum((1, 2)), 3, CEMConfig(population=64, horizon=3))
    assert not torch.all(per_step[0][..., -1] == per_step[0][:, :1, -1])  # the paper's way: per step


def test_a_goal_hand_is_not_searched():
    """--hand-init goal: every candidate's hand entry is the goal's closure (the cost may not see the hand);
    the rest is still optimized."""
    target = torch.tensor([[0.5, -1.2, -0.9], [1.5, 0.0, -0.9], [-0.4, 0.9, -0.9]])  # (H=3, dim=3): hand last
    seen = []

    def cost(x):
        seen.append(x.clone())
        return ((x[..., :-1] - target[:, :-1]) ** 2).sum((1, 2))  # blind to the hand

    cfg = CEMConfig(population=64, iterations=25, horizon=3, elites=8, seed=3, hand_init="goal")
    closed = cfg.initial_mean(3, hand=1.0)  # the goal shows the hand closed: plan unit 1
    assert closed is not None and torch.all(closed[:, -1] == 1.0) and torch.all(closed[:, :-1] == 0)
    result = cem(cost, 3, cfg, closed)
    torch.testing.assert_close(result.actions[:, :-1], target[:, :-1], atol=0.05, rtol=0)
    assert all(torch.all(x[..., -1] == 1.0) for x in seen)  # never searched
    free = []
    cem(lambda x: free.append(x) or cost(x), 3, CEMConfig(population=64, horizon=3, hand_init="hold"), closed)
    assert not torch.all(free[0][..., -1] == 1.0)  # under hold it is searched from there


def test_a_touch_cost_finds_the_plan_whose_imagined_touch_matches_the_goal():
    """Where the imagined scene is the same for every plan (a grasp the camera cannot see), the vision
    cost ranks nothing and the touch term finds the plan that gives the goal's touch."""
    scale = ActionScale(np.full(3, 0.02, np.float32), np.full(3, 0.1, np.float32))
    mix = torch.randn(3 * PLAN_DIM, 2 * 4, generator=torch.Generator().manual_seed(5))
    scene = torch.randn(6, 4, generator=torch.Generator().manual_seed(6))

    def rollout(chunks):  # (P, H, A, 8) -> vision (P, H, 6, 4), touch (P, H, 2, 4)
        p, h = chunks.shape[:2]
        plan = chunks[..., :7].mean(dim=2).reshape(p, -1)  # back to plan-ish units
        touch = (plan @ mix).reshape(p, 1, 2, 4).expand(p, h, 2, 4)
        return scene.expand(p, h, 6, 4), touch

    target = torch.zeros(3, PLAN_DIM)
    target[:, 2] = -0.8
    goal_touch = rollout(scale.to_chunks(target)[None])[1][0, -1]
    vision_only = latent_goal_cost(lambda c: rollout(c)[0], scene, scale)
    candidates = torch.randn(8, 3, PLAN_DIM, generator=torch.Generator().manual_seed(7))
    assert torch.unique(vision_only(candidates)).numel() == 1  # vision cannot tell the plans apart
    cost = latent_touch_goal_cost(rollout, scene, goal_touch, scale)
    start = float(cost(torch.zeros(1, 3, PLAN_DIM))[0])
    result = cem(cost, PLAN_DIM, CEMConfig(horizon=3, iterations=8, seed=0))
    blind = cem(vision_only, PLAN_DIM, CEMConfig(horizon=3, iterations=8, seed=0)).actions
    blind_cost = float(cost(blind[None])[0])
    assert result.cost < 0.3 * start and result.cost < 0.3 * blind_cost  # its touch is near the goal's
    # an equal per-element error weighs the same in both streams (weight 1), and twice with weight 2
    one = lambda v, t: lambda c: (scene.expand(c.shape[0], 1, 6, 4) + v, goal_touch.expand(c.shape[0], 1, 2, 4) + t)  # noqa: E731
    both = latent_touch_goal_cost(one(0.5, 0.5), scene, goal_touch, scale)(torch.zeros(1, 3, PLAN_DIM))
    seen = latent_touch_goal_cost(one(0.5, 0.0), scene, goal_touch, scale)(torch.zeros(1, 3, PLAN_DIM))
    torch.testing.assert_close(both, 2 * seen)
    felt2 = latent_touch_goal_cost(one(0.0, 0.5), scene, goal_touch, scale, weight=2.0)(torch.zeros(1, 3, PLAN_DIM))
    torch.testing.assert_close(felt2, 2 * seen)
    with pytest.raises(CEMError, match="touch weight"):
        latent_touch_goal_cost(rollout, scene, goal_touch, scale, weight=0.0)
    blind_rollout = lambda c: (rollout(c)[0], None)  # noqa: E731  # a vision-only model's rollout
    with pytest.raises(CEMError, match="imagines no touch"):
        latent_touch_goal_cost(blind_rollout, scene, goal_touch, scale)(torch.zeros(1, 3, PLAN_DIM))


@pytest.mark.parametrize("hand_init", ["zero", "goal"])
def test_draw_is_cems_first_iteration(hand_init):
    """What eval-ranking ranks is what CEM samples first: the same seed, mean, spread, clip and hand."""
    from vtwm.cem import draw, initial_distribution

    cfg = CEMConfig(population=9, iterations=1, horizon=4, seed=3, hand_init=hand_init, hand_constant=True,
                    noise_beta=1.0, init_std=2.0, bound=1.5)  # fmt: skip
    init = cfg.initial_mean(7, 0.9)
    seen = []
    cem(lambda x: seen.append(x.clone()) or x.square().sum((1, 2)), 7, cfg, init)
    mean, std = initial_distribution(cfg, 7, init)
    drawn = draw(mean, std, cfg, torch.Generator().manual_seed(3))
    assert torch.equal(drawn, seen[0])
    assert drawn.abs().max() <= 1.5 and (drawn[..., -1] == drawn[:, :1, -1]).all()  # clipped; one hand per plan
    if hand_init == "goal":
        assert torch.allclose(drawn[..., -1], torch.tensor(2 * 0.9 - 1))  # the goal's hand, not searched
