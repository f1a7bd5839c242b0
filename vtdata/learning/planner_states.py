"""The states a latent-cost planner is fooled by, for training the scene encoder on them (hard negatives).

A latent cost learned from recorded frames and random candidates still misleads CEM where CEM ends:
on push, its plans end at the latent distance a state 2-4 cm from the subgoal has along the
demonstrated path, but 7-10 cm from it, the wrist turned 70-100 degrees away (docs/study-log.md,
fourth session). Random candidates (:mod:`vtdata.learning.candidates`) rarely land there, because CEM
gets there by minimizing this very cost. :func:`planner_frames` runs that search: from every
``stride``-th frame of each recorded episode (replayed from its seed under its stored actions), CEM
with the true simulator as its model (:class:`teleop.rollout.BatchRollout`) plans towards the frame
``ahead`` seconds later through ``encoder``'s latent cost, as the oracle planner does, and keeps the
``keep`` candidates whose end frames that cost ranks nearest the goal, with the positions of the task
objects and the wrist there (privileged state, used only to train). Most are not at the goal: with
their true positions, the metric loss learns to tell them from it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.learning.candidates import PLAN_RATE, action_chunks
from vtwm.cem import CEMConfig
from vtwm.encoders.base import FrameEncoder

logger = logging.getLogger(__name__)

Result = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # frames, points, costs, gaps of one start state


def planner_frames(
    ds: VtDataset,
    encoder: FrameEncoder,
    keep: int,
    stride: int,
    ahead: float = 1.0,
    seed: int = 0,
    progress: bool = True,
    config: CEMConfig | None = None,
    cache: Path | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The end frames of the ``keep`` lowest-cost candidates of a latent-cost CEM per start state.

    CEM runs with the paper's sizes (population, iterations, horizon, elites, spread) unless
    ``config`` says otherwise, and always as the study plans: the hand held at the goal frame's
    closure for the whole plan (``hand_init="goal"``, ``hand_constant``), in ``ds``'s own action scale.

    Args:
        ds: A recorded dataset (its simulation settings, seeds and actions are replayed).
        encoder: The scene encoder whose latent cost CEM minimizes (the one to be refined).
        keep: Candidates kept per start state, those of lowest latent cost over all iterations.
        stride: Recorded frames between start states [frames].
        ahead: The goal is the recorded state this long after the start [s].
        seed: Seed of CEM's sampling (each start adds its index).
        progress: Show a progress bar over start states.
        config: CEM's sizes (None: the paper's).
        cache: A folder to keep each start state's result in as it finishes (under a key of the
            encoder's identity and these settings), so an interrupted search resumes where it stopped;
            None: nothing kept.

    Returns:
        ``frames (N, H, W, 3)`` uint8 at the recording's camera size, ``points (N, O + 1, 3)`` (each
        task object's position, then the wrist's [m]), ``costs (N,)``: each kept state's latent cost,
        ascending per start state, and ``gaps (N,)``: its privileged distance to its goal (the wrist's
        plus every object's [m]); start by start, in episode and frame order.
    """
    import torch

    from teleop.camera import SceneCamera
    from teleop.env import SimEnv
    from teleop.names import PALM_SITE
    from teleop.rollout import BatchRollout
    from teleop.scene import SCENE_CAMERA
    from vtdata.eval.planners import object_positions
    from vtwm.cem import PLAN_DIM, ActionScale, cem, latent_goal_cost

    if keep < 1 or stride < 1 or ahead <= 0:
        raise VtdataError(
            f"planner states per start and the stride must be >= 1 and ahead > 0 [s], got {keep}, {stride}, {ahead}"
        )
    config = dataclasses.replace(config or CEMConfig(), hand_init="goal", hand_constant=True)
    if keep > config.population * config.iterations:
        raise VtdataError(f"cannot keep {keep} of {config.population * config.iterations} candidates per start")
    gap = round(ahead * ds.fps)
    episodes = [ds.episode(e, []).columns for e in range(ds.total_episodes)]
    actions = [np.stack(list(c[schema.ACTION_KEY])).astype(np.float32) for c in episodes]  # (T, 8) each
    scale = ActionScale.from_chunks(action_chunks(actions, ds.fps, PLAN_RATE))
    starts = start_states([len(a) for a in actions], gap, stride)
    if not starts:
        raise VtdataError(f"{ds.root}: no episode is longer than {ahead:g} s, so no start state has a goal")
    if cache is not None:
        key = json.dumps([encoder.identity, keep, stride, ahead, seed, dataclasses.asdict(config)], sort_keys=True)
        cache = cache / hashlib.sha256(key.encode()).hexdigest()[:16]
        cache.mkdir(parents=True, exist_ok=True)
    kept: dict[tuple[int, int], Result | None] = {start: _load(cache, start) for start in starts} if cache else {}
    cfg = ds.env_config(render_camera=False, render_tactile=False)
    env = SimEnv(ds.task, cfg)
    camera = SceneCamera(env.model, SCENE_CAMERA, cfg.camera_height, cfg.camera_width)
    batch = BatchRollout(env, config.population)
    palm = env.model.site(PALM_SITE).id

    def look() -> tuple[np.ndarray, np.ndarray]:  # the scene frame and the points of env's state now
        objects = object_positions(env.task.environment_state(env.data))
        return camera.render(env.data, env.task.decorate_scene), np.vstack([objects, env.data.site_xpos[palm][None]])

    bar = tqdm(total=len(starts), desc=f"planner states of {ds.root.name}", disable=not progress)
    try:
        for e in sorted({e for e, _ in starts}):
            wanted = {t for k, t in starts if k == e and kept.get((k, t)) is None}
            bar.update(sum(k == e for k, _ in starts) - len(wanted))  # done before
            if not wanted:
                continue
            hand = float(env.reset(ds.record(e).seed).hand_state)  # the hand's closure in the frame now
            snapshots, goals = {}, {}
            for t, action in enumerate(actions[e]):
                if t in wanted:
                    snapshots[t] = env.snapshot()
                if t - gap in wanted:
                    goals[t - gap] = (*look(), hand)
                hand = float(env.step(action).hand_state)
            for t in sorted(wanted):
                goal_frame, goal_points, goal_hand = goals[t]
                with torch.no_grad():
                    goal = encoder.encode(torch.from_numpy(goal_frame[None]))[0]  # (Sv, Dv)
                seen: list[tuple[float, np.ndarray, np.ndarray]] = []  # (latent cost, frame, points)

                ends: list[tuple[np.ndarray, np.ndarray]] = []  # the last iteration's candidates

                def rollout(chunks: torch.Tensor, state=snapshots[t], ends=ends) -> torch.Tensor:  # (P, H, A, 8)
                    batch.run(state, chunks.reshape(chunks.shape[0], -1, 8).numpy().astype(np.float64))
                    ends.clear()
                    for p in range(chunks.shape[0]):
                        batch.load(p)
                        ends.append(look())
                    with torch.no_grad():  # the last frames' latents, as the oracle's imagined ones (P, 1, Sv, Dv)
                        return encoder.encode(torch.from_numpy(np.stack([f for f, _ in ends])))[:, None]

                latent = latent_goal_cost(rollout, goal, scale)  # the oracle planner's cost

                def cost(plan: torch.Tensor, latent=latent, ends=ends, seen=seen) -> torch.Tensor:
                    values = latent(plan)  # (P,)
                    seen.extend((float(v), f, q) for v, (f, q) in zip(values, ends, strict=True))
                    seen.sort(key=lambda s: s[0])
                    del seen[keep:]
                    return values

                run = dataclasses.replace(config, seed=seed + starts.index((e, t)))
                cem(cost, PLAN_DIM, run, run.initial_mean(PLAN_DIM, goal_hand))
                kept[(e, t)] = result = (
                    np.stack([f for _, f, _ in seen]),
                    np.stack([q for _, _, q in seen]),
                    np.asarray([v for v, _, _ in seen]),
                    np.asarray([np.linalg.norm(q - goal_points, axis=1).sum() for _, _, q in seen]),
                )
                if cache is not None:
                    _save(cache, (e, t), result)
                bar.update()
                bar.set_postfix(gap_cm=f"{100 * np.median(result[3]):.1f}")
    finally:
        bar.close()
        camera.close()
        env.close()
    results = [kept[start] for start in starts]
    frames, points, costs, gaps = (np.concatenate([r[i] for r in results if r is not None]) for i in range(4))
    logger.info(
        "%d planner states from %d starts of %s: median %.1f cm from their goals",
        len(frames), len(starts), ds.root, 100 * float(np.median(gaps)),
    )  # fmt: skip
    return frames, points, costs, gaps


def start_states(lengths: list[int], gap: int, stride: int) -> list[tuple[int, int]]:
    """``(episode, frame)`` of every ``stride``-th frame that has a recorded frame ``gap`` frames later, for
    episodes of ``lengths`` frames: where :func:`planner_frames` searches from, in its order."""
    return [(e, t) for e, n in enumerate(lengths) for t in range(0, n - gap, stride)]


def _path(cache: Path, start: tuple[int, int]) -> Path:
    return cache / f"episode_{start[0]:06d}_frame_{start[1]:06d}.npz"


def _load(cache: Path, start: tuple[int, int]) -> Result | None:
    """One start state's kept result, or None when it has not finished."""
    path = _path(cache, start)
    if not path.is_file():
        return None
    with np.load(path) as f:
        return f["frames"], f["points"], f["costs"], f["gaps"]


def _save(cache: Path, start: tuple[int, int], result: Result) -> None:
    """Write one start state's result whole or not at all (a temporary file renamed)."""
    path = _path(cache, start)
    part = path.with_suffix(".part.npz")
    np.savez(part, frames=result[0], points=result[1], costs=result[2], gaps=result[3])
    os.replace(part, path)
