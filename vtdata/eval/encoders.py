"""Can a latent cost plan at all? Whether an encoder's latent distances rank states as the task does.

A planner scores candidates by the L2 distance of their last imagined vision latent to the goal's. That
can only work if, among the states of a scene, latent distance to a goal grows with the distance of the
task objects (and the wrist) from where the goal shows them. Measured on recorded frames: per episode,
the goal is its last frame (or a phase boundary); over the episode's frames, the Spearman rank
correlation between the latent distance to the goal and the privileged distance to it.

Recorded frames are the demonstrator's; a planner scores other states, those its candidates reach.
:func:`candidate_ranking` measures the same on those: from each trial's start, the true simulator runs a
batch of candidates drawn as CEM draws its first iteration, and the latent cost of each end state is
ranked against its privileged distance to the trial's first subgoal.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.learning.cache import cache_info, find_cache


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation of two samples (average ranks for ties); nan when one is constant."""
    ra, rb = _ranks(a), _ranks(b)
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x))
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=ranks)
    return (sums / counts)[inverse]


def latent_ranking(root: Path, stride: int = 3) -> dict:
    """Per episode of the dataset's current cache, the rank correlation between each frame's vision
    latent distance to the episode's last frame and (a) the objects' distance to where they end,
    (b) that plus the wrist's. Returns the means over episodes (and the per-episode values)."""
    ds = VtDataset(root)
    folder = find_cache(root)
    vision = np.load(folder / "vision.npy", mmap_mode="r")
    ends = np.load(folder / "episode_ends.npy")
    cols = ds.read_columns(["episode_index", "frame_index", schema.ENV_KEY, schema.STATE_KEY])
    order = np.lexsort((np.asarray(cols["frame_index"]), np.asarray(cols["episode_index"])))
    env = np.stack(list(cols[schema.ENV_KEY]))[order].astype(np.float64)
    wrist = np.stack(list(cols[schema.STATE_KEY]))[order][:, :3].astype(np.float64)
    objects = env.reshape(len(env), -1, 7)[..., :3]
    rows = []
    start = 0
    for end in ends:
        idx = np.arange(start, int(end), stride)
        goal = int(end) - 1
        start = int(end)
        if len(idx) < 5:
            continue
        lat = np.linalg.norm(
            (np.asarray(vision[idx], np.float32) - np.asarray(vision[goal], np.float32)).reshape(len(idx), -1), axis=1
        )
        obj = np.linalg.norm(objects[idx] - objects[goal], axis=2).sum(1)
        both = obj + np.linalg.norm(wrist[idx] - wrist[goal], axis=1)
        moved = float(obj.max())
        rows.append(
            {"objects": spearman(lat, obj) if moved > 0.01 else float("nan"), "objects_and_wrist": spearman(lat, both)}
        )

    def mean(key: str) -> float:
        values = [r[key] for r in rows if np.isfinite(r[key])]
        return float(np.mean(values)) if values else float("nan")

    return {
        "encoder": cache_info(root)["identities"]["scene"],
        "episodes": len(rows),
        "episodes_with_moving_objects": sum(np.isfinite(r["objects"]) for r in rows),
        "spearman_objects": mean("objects"),
        "spearman_objects_and_wrist": mean("objects_and_wrist"),
        "per_episode": rows,
    }


def candidate_ranking(
    root: Path, task: str, seeds: list[int], population: int = 36, horizon: int = 12, subgoal_every: float = 0.0,
    near_goal: float = 0.0,
) -> dict:  # fmt: skip
    """Per trial seed (the paper protocol's start and first subgoal; with ``subgoal_every`` [s], the
    intermediate subgoal that soon, see :class:`~vtdata.eval.plan_config.PlanEvalConfig`), the rank correlation
    between the latent cost and the privileged distance of ``population`` candidates' end states, drawn
    from CEM's initial distribution and run in the true simulator (the oracle planner). Returns the mean
    and the per-seed values.

    With ``near_goal`` > 0 the result also holds ``near_goal``: the same ranking, from the same
    demonstrations, of candidates that start at the subgoal's own state with ``near_goal`` times CEM's
    initial spread. Their end states lie around the goal, where a planner's last calls decide, so it says
    how precise the cost is there (the first draws from the start end tens of cm away, and rank well
    while the cost cannot tell a state 10 cm off from the goal). ``median_privileged_m`` says how near the
    candidates ended."""
    import torch

    from teleop.env import SimEnv
    from vtdata.eval.plan import PlanEvalConfig, make_planner, oracle_encoder, setup_trial
    from vtdata.eval.planners import Goal, Observation
    from vtdata.learning.cache import load_caches
    from vtwm.cem import ActionScale, CEMConfig

    cem = CEMConfig(population=population, horizon=horizon)
    ds = VtDataset(root)
    scale = ActionScale.from_chunks(np.concatenate(load_caches([root], use_tactile=False).actions))
    latent_cfg = PlanEvalConfig(task=task, cem=cem, subgoal_every=subgoal_every)
    oracle = make_planner("oracle", latent_cfg, root, scale)
    privileged = make_planner("oracle", PlanEvalConfig(task=task, cem=cem, cost="privileged"), root, scale)
    encoder = oracle_encoder(root)
    env = SimEnv(task, ds.env_config(render_tactile=False))
    rows: list[dict] = []
    near_rows: list[dict] = []

    def ranked(state: Any, goal: Goal, spread: float, seed: int, phase: str) -> dict:
        """The latent cost of ``population`` candidates from ``state``, ranked against their privileged one."""
        env.restore(state)
        obs = Observation(torch.zeros(0), None, torch.zeros(0), env.snapshot())
        g = torch.Generator().manual_seed(seed)
        plans = (spread * torch.randn((population, horizon, 7), generator=g)).clamp(-cem.bound, cem.bound)
        lat = oracle.batched_cost(obs, goal)(plans).numpy()
        priv = privileged.batched_cost(obs, goal)(plans).numpy()
        return {"seed": seed, "phase": phase, "spearman": spearman(lat, priv),
                "best_privileged_m": float(priv.min()), "latent_pick_m": float(priv[int(np.argmin(lat))]),
                "median_privileged_m": float(np.median(priv))}  # fmt: skip

    try:
        for seed in seeds:
            demo = setup_trial(env, latent_cfg, seed)
            milestone = demo.subgoals[0]
            assert milestone.frame.scene is not None
            goal = Goal.of_frame(encoder.encode_scene(milestone.frame.scene), milestone.frame)
            rows.append(ranked(demo.start.state, goal, cem.init_std, seed, milestone.phase))
            if near_goal > 0:
                near_rows.append(ranked(milestone.state, goal, near_goal * cem.init_std, seed, milestone.phase))
    finally:
        env.close()
        oracle.close()
        privileged.close()
    result = _summary(root, rows)
    if near_goal > 0:
        result["near_goal"] = {"spread": near_goal, **_summary(root, near_rows)}
    return result


def _summary(root: Path, rows: list[dict]) -> dict:
    """The encoder, the mean Spearman over the seeds where it is defined, and the per-seed rows."""
    values = [r["spearman"] for r in rows if np.isfinite(r["spearman"])]
    return {"encoder": cache_info(root)["identities"]["scene"], "spearman": float(np.mean(values)) if values else float("nan"),
            "per_seed": rows}  # fmt: skip
