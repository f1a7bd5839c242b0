"""Frames of the states a planner's candidates reach, for training the scene encoder on them.

CEM scores each candidate plan by the latent distance of its last frame to the goal's. An encoder
trained on demonstrations has only seen states along the demonstrated paths, and the end states of
CEM's candidates lie off them (the arm 0.2-0.5 m from the subgoal, in every direction): there a
latent cost trained on recorded frames alone hardly ranks the candidates (Spearman about 0.1-0.4 on
push). :func:`candidate_frames` makes those states: from every ``stride``-th frame of each recorded
episode (the episode replayed from its seed under its stored actions, which reproduces it exactly),
``per`` random plans drawn as CEM draws its first iteration (its initial spread and horizon, in the
dataset's action scale) run in the true simulator (:class:`teleop.rollout.BatchRollout`, no sensing
on the way), and each end state is rendered by the scene camera, with the positions of the task
objects and the wrist there (privileged state, used only to train; the encoder still sees pixels).
"""

from __future__ import annotations

import logging

import numpy as np
from tqdm import tqdm

from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError

logger = logging.getLogger(__name__)

PLAN_RATE = 6.0  # the planner's step rate [Hz], as the world models' (vtwm.latents.load_cache)


def action_chunks(actions: list[np.ndarray], fps: float, rate: float = PLAN_RATE) -> np.ndarray:
    """The recorded actions of each episode cut into ``rate`` Hz chunks ``(N, fps / rate, 8)``, every
    start phase of at least two steps, as :func:`vtwm.latents.load_cache` cuts them for the world
    models and the planner (whose action scale is fitted to them)."""
    from vtwm.latents import step_starts

    stride = round(fps / rate)
    chunks = [
        np.stack([episode[i : i + stride] for i in idx])
        for episode in actions
        for idx in step_starts(0, len(episode), stride)
    ]
    if not chunks:
        raise VtdataError(f"no episode is long enough for two {rate:g} Hz steps ({2 * stride} frames)")
    return np.concatenate(chunks).astype(np.float32)


def candidate_frames(
    ds: VtDataset, per: int, stride: int, seed: int = 0, progress: bool = True, spreads: tuple[float, ...] = (1.0,)
) -> tuple[np.ndarray, np.ndarray]:
    """The end frames of ``per`` CEM-drawn plans from every ``stride``-th recorded frame of ``ds``.

    Args:
        ds: A recorded dataset (its simulation settings, seeds and actions are replayed).
        per: Plans per start state and spread.
        stride: Recorded frames between start states.
        seed: Seed of the plans.
        progress: Show a progress bar over episodes.
        spreads: Multiples of CEM's initial spread to draw plans with (below 1: the narrower spreads of
            its later iterations, whose candidates end close to one another).

    Returns:
        ``frames (N, H, W, 3)`` uint8 at the recording's camera size, and ``points (N, O + 1, 3)``:
        each task object's position, then the wrist's [m].
    """
    import torch

    from teleop.camera import SceneCamera
    from teleop.env import SimEnv
    from teleop.names import PALM_SITE
    from teleop.rollout import BatchRollout
    from teleop.scene import SCENE_CAMERA
    from vtwm.cem import ActionScale, CEMConfig

    if per < 1 or stride < 1:
        raise VtdataError(f"candidate plans per state and the stride must be >= 1, got {per} and {stride}")
    if not spreads or min(spreads) <= 0:
        raise VtdataError(f"candidate spreads must be > 0, got {list(spreads)}")
    episodes = [ds.episode(e, []).columns for e in range(ds.total_episodes)]
    actions = [np.stack(list(c[schema.ACTION_KEY])).astype(np.float32) for c in episodes]  # (T, 8) each
    scale = ActionScale.from_chunks(action_chunks(actions, ds.fps))
    cem = CEMConfig()
    cfg = ds.env_config(render_camera=False, render_tactile=False)
    env = SimEnv(ds.task, cfg)
    camera = SceneCamera(env.model, SCENE_CAMERA, cfg.camera_height, cfg.camera_width)
    count = per * len(spreads)
    batch = BatchRollout(env, count)
    spread = torch.tensor(spreads, dtype=torch.float32).repeat_interleave(per)[:, None, None]  # (count, 1, 1)
    palm = env.model.site(PALM_SITE).id
    generator = torch.Generator().manual_seed(seed)
    frames: list[np.ndarray] = []
    points: list[np.ndarray] = []
    try:
        for e in tqdm(range(ds.total_episodes), desc=f"candidate states of {ds.root.name}", disable=not progress):
            env.reset(ds.record(e).seed)
            for t, action in enumerate(actions[e]):
                if t % stride == 0:
                    state = env.snapshot()
                    plans = spread * cem.init_std * torch.randn((count, cem.horizon, 7), generator=generator)
                    chunks = scale.to_chunks(plans.clamp(-cem.bound, cem.bound)).reshape(count, -1, 8)
                    batch.run(state, chunks.numpy().astype(np.float64))
                    for p in range(count):
                        batch.load(p)
                        frames.append(camera.render(env.data, env.task.decorate_scene))
                        objects = np.asarray(env.task.environment_state(env.data), np.float64).reshape(-1, 7)[:, :3]
                        points.append(np.vstack([objects, env.data.site_xpos[palm][None]]))
                    env.restore(state, observe=False)
                env.step(action)
    finally:
        camera.close()
        env.close()
    logger.info("%d candidate end frames from %d episodes of %s", len(frames), ds.total_episodes, ds.root)
    return np.stack(frames), np.stack(points)
