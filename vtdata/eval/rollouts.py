"""Contact-perception metrics of imagined rollouts on held-out episodes (VT-WM's object permanence and
causal compliance).

Each held-out episode (the checkpoint's validation split) is cut into segments of ``context`` true
6 Hz frames followed by ``horizon`` steps imagined under the recorded actions. A linear probe,
fit on the training episodes' real vision latents, reads every object's image position (the
recorded ``observation.environment_state`` projected with the scene camera) off a latent; real and
imagined trajectories both go through it. Objects the ground truth moves (more than ``moving_m``)
score object permanence; objects it leaves still (less than ``still_m``) score causal compliance:
both the Fréchet distance between the real and the imagined trajectory, relative to the start and
normalized by the real trajectory's length (at least ``floor_px``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from teleop.camera import project
from teleop.scene import SCENE_FOVY
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.eval.observe import checkpoint_datasets
from vtdata.learning.cache import cache_rows
from vtwm.data import LatentEpisodes
from vtwm.diagnostics import imagination_report, report_lines
from vtwm.encoders.base import FrameDecoder
from vtwm.metrics import LinearProbe, normalized_frechet, paired_t_test
from vtwm.model import WorldModel
from vtwm.tracking import CoTracker

logger = logging.getLogger(__name__)

METRICS = ("object_permanence", "causal_compliance")


@dataclass
class RolloutEvalConfig:
    """What ``vtdata eval-rollouts`` does.

    Attributes:
        context: True 6 Hz frames before each imagined segment.
        horizon: Imagined 6 Hz steps per segment (12 = 2 s).
        moving_m: An object moved by the ground truth more than this in a segment is "moving" [m].
        still_m: An object moved less than this is "still" (no force acts on it) [m].
        floor_px: Smallest normalizer of the Fréchet distance [px].
        probe_alpha: Ridge penalty of the position probe.
        tracker: probe (a linear probe reads positions off latents) or cotracker:FOLDER_OR_HUB_ID
            (CoTracker follows the objects' start positions through the decoded real and imagined
            frames, as the paper does; needs a vision decoder and CoTracker weights).
    """

    context: int = 2
    horizon: int = 12
    moving_m: float = 0.01
    still_m: float = 0.002
    floor_px: float = 10.0
    probe_alpha: float = 1.0
    tracker: str = "probe"

    def __post_init__(self) -> None:
        if self.tracker != "probe" and not self.tracker.startswith("cotracker:"):
            raise VtdataError(f"Unknown tracker {self.tracker!r}. Valid: probe, cotracker:FOLDER_OR_HUB_ID")
        if self.context < 1 or self.horizon < 1:
            raise VtdataError(f"context and horizon must be >= 1, got {self.context} and {self.horizon}")
        if not 0 < self.still_m <= self.moving_m:
            raise VtdataError("need 0 < still_m <= moving_m")


def object_pixels(root: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Per cache row: objects' world positions ``(N, O, 3)`` [m] and image positions ``(N, O, 2)`` [px],
    and the object names."""
    rows = cache_rows(root)
    objects, env = rows.objects, rows.env_state
    pos = env.reshape(len(env), len(objects), 7)[..., :3] if objects else np.zeros((len(env), 0, 3))
    cfg = VtDataset(root).env_config()
    px = project(
        pos, np.asarray(cfg.camera_pos), np.asarray(cfg.camera_target), SCENE_FOVY, cfg.camera_height, cfg.camera_width
    )
    return pos, px, objects


def fit_probe(data: LatentEpisodes, entries: list[int], pixels: np.ndarray, alpha: float) -> LinearProbe:
    """Probe from real vision latents to objects' image positions, on ``entries`` of ``data``."""
    x = np.concatenate([data.vision[e] for e in entries])
    y = np.concatenate([pixels[data.frames[e]].reshape(len(data.frames[e]), -1) for e in entries])
    return LinearProbe(alpha).fit(x, y)


def first_phases(data: LatentEpisodes, entries: list[int]) -> list[int]:
    """Of ``entries``, the first 6 Hz phase of each recorded episode (the others are the same motion
    1/30 s later)."""
    return [e for e in entries if e == 0 or data.groups[e] != data.groups[e - 1]]


def segments(data: LatentEpisodes, entries: list[int], cfg: RolloutEvalConfig) -> list[tuple[int, int]]:
    """(entry, start step) of the segments of ``context + horizon`` steps: every ``horizon`` steps from
    the start, and one more ending with the episode (contact often comes last: a short episode would
    otherwise be scored only before it)."""
    length = cfg.context + cfg.horizon
    out = []
    for e in entries:
        last = len(data.vision[e]) - length
        starts = list(range(0, last + 1, cfg.horizon))
        if starts and starts[-1] != last:
            starts.append(last)
        out += [(e, s) for s in starts]
    return out


@torch.no_grad()
def imagine(model: WorldModel, data: LatentEpisodes, entry: int, start: int, cfg: RolloutEvalConfig) -> np.ndarray:
    """Imagined vision latents ``(horizon, Sv, Dv)`` of one segment under its recorded actions."""
    c, h = cfg.context, cfg.horizon
    vision = torch.from_numpy(data.vision[entry][start : start + c])
    tactile = torch.from_numpy(data.tactile[entry][start : start + c]) if model.config.use_tactile else None
    actions = torch.from_numpy(data.actions[entry][start : start + c - 1 + h])[None]
    return model.rollout(vision, actions, tactile)[0][0].numpy()


Trajectories = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def probe_trajectories(probe: LinearProbe) -> Trajectories:
    """(real latents (h+1, ...), imagined latents (h, ...), start pixels (O, 2)) -> real and imagined
    image trajectories ``(h+1, O, 2)``, both read by the probe (the imagined one starts at the real start)."""

    def read(real: np.ndarray, imagined: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n_obj = len(start)
        r = probe.predict(real).reshape(len(real), n_obj, 2)
        return r, np.concatenate([r[:1], probe.predict(imagined).reshape(len(imagined), n_obj, 2)])

    return read


def cotracker_trajectories(tracker: CoTracker, decoder: FrameDecoder, camera_hw: tuple[int, int]) -> Trajectories:
    """Both trajectories tracked by CoTracker through decoded frames, from the objects' start pixels
    (given in camera pixels, rescaled to the decoder's frames and back)."""

    def read(real: np.ndarray, imagined: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad():
            frames_r = decoder.decode(torch.from_numpy(real)).numpy()
            frames_i = decoder.decode(torch.from_numpy(imagined)).numpy()
        scale = np.array([frames_r.shape[2] / camera_hw[1], frames_r.shape[1] / camera_hw[0]])
        points = start * scale
        r = tracker.track(frames_r, points) / scale
        i = tracker.track(np.concatenate([frames_r[:1], frames_i]), points) / scale
        return r, i

    return read


def score_model(
    model: WorldModel,
    data: LatentEpisodes,
    segs: list[tuple[int, int]],
    trajectories: Trajectories,
    world: np.ndarray,
    pixels: np.ndarray,
    cfg: RolloutEvalConfig,
) -> dict[str, list[float]]:
    """Per-sample scores (one per segment and qualifying object, in a fixed order) of each metric."""
    scores: dict[str, list[float]] = {m: [] for m in METRICS}
    n_obj = world.shape[1]
    for entry, start in segs:
        c, h = cfg.context, cfg.horizon
        rows = data.frames[entry][start + c - 1 : start + c + h]  # last context frame, then the imagined steps
        real_latents = data.vision[entry][start + c - 1 : start + c + h]
        real, imag = trajectories(real_latents, imagine(model, data, entry, start, cfg), pixels[rows[0]])
        moved = np.linalg.norm(world[rows] - world[rows[0]], axis=-1).max(0)  # (O,)
        for k in range(n_obj):
            value = normalized_frechet(real[:, k], imag[:, k], cfg.floor_px)
            if moved[k] > cfg.moving_m:
                scores["object_permanence"].append(value)
            elif moved[k] < cfg.still_m:
                scores["causal_compliance"].append(value)
    return scores


def _summary(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=np.float64)
    if not len(a):
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std()), "n": len(a)}


def evaluate_rollouts(
    checkpoints: list[Path], names: list[str], dataset: Path | list[Path] | None, cfg: RolloutEvalConfig
) -> dict:
    """The report of ``vtdata eval-rollouts`` for one or more checkpoints trained on the same data.

    A multi-task checkpoint (several datasets) is scored per task: each dataset's held-out episodes,
    with its own probe (its objects); the report then has ``per_task`` and, per metric, task -> model.
    """
    from vtdata.learning.cache import load_caches
    from vtwm.checkpoint import load_model

    loaded = [load_model(c) for c in checkpoints]
    roots = checkpoint_datasets(checkpoints[0], loaded[0][1], dataset)
    data = load_caches(roots, use_tactile=any(m.config.use_tactile for m, _ in loaded))
    for path, (_, ckpt) in zip(checkpoints, loaded, strict=True):
        if ckpt["encoder_identity"] != data.identity:
            raise VtdataError(
                f"{path} was trained on other latents than the current caches of {', '.join(map(str, roots))}"
            )
    train_cfg = loaded[0][1]["train_config"]
    train, held_out = data.split(train_cfg["val_fraction"], train_cfg["seed"])
    reports: dict[str, dict] = {}
    for i, root in enumerate(roots):
        task = VtDataset(root).task
        key = task if task not in reports else f"{task}#{i}"
        reports[key] = _dataset_report(
            root, data, data.of_source(train, i), data.of_source(held_out, i), loaded, names, checkpoints, cfg
        )
        reports[key]["datasets"] = [str(r) for r in roots]
    if len(reports) == 1:
        return next(iter(reports.values()))
    combined: dict = {"task": list(reports), "datasets": [str(r) for r in roots], "per_task": reports}
    for metric in METRICS:
        combined[metric] = {t: r[metric] for t, r in reports.items()}
    if len(names) == 2:
        combined["t_test"] = {t: r["t_test"] for t, r in reports.items()}
    return combined


def _dataset_report(
    root: Path,
    data: LatentEpisodes,
    train: list[int],
    held_out: list[int],
    loaded: list[tuple[WorldModel, dict]],
    names: list[str],
    checkpoints: list[Path],
    cfg: RolloutEvalConfig,
) -> dict:
    """One dataset's (task's) part of the report, from its training and held-out entries of ``data``."""
    world, pixels, objects = object_pixels(root)
    if not objects:
        raise VtdataError(f"{root} records no objects; there are no trajectories to score")
    phase0 = first_phases(data, held_out)
    if not phase0:
        logger.warning("the checkpoint holds out no episode of %s; scoring training episodes", root)
        phase0 = first_phases(data, train)
    probe = fit_probe(data, train, pixels, cfg.probe_alpha)
    segs = segments(data, phase0, cfg)
    if not segs:
        raise VtdataError(
            f"no held-out episode of {root} has {cfg.context + cfg.horizon} steps at 6 Hz; lower --horizon or record longer"
        )
    probe_rows = np.concatenate([data.frames[e] for e in phase0])
    probe_err = probe.predict(np.concatenate([data.vision[e] for e in phase0])) - pixels[probe_rows].reshape(
        len(probe_rows), -1
    )
    if cfg.tracker == "probe":
        trajectories = probe_trajectories(probe)
    else:
        from vtdata.learning.cache import cache_specs
        from vtdata.learning.encoders import scene_decoder

        decoder = scene_decoder(VtDataset(root), cache_specs(root)["vision"], "CoTracker")
        env_cfg = VtDataset(root).env_config()
        tracker = CoTracker(cfg.tracker.removeprefix("cotracker:"))
        trajectories = cotracker_trajectories(tracker, decoder, (env_cfg.camera_height, env_cfg.camera_width))
    per_model = {
        n: score_model(m, data, segs, trajectories, world, pixels, cfg) for n, (m, _) in zip(names, loaded, strict=True)
    }
    report: dict = {
        "dataset": str(root),
        "task": VtDataset(root).task,
        "episodes": sorted({data.groups[e] for e in phase0}),
        "segments": len(segs),
        "objects": objects,
        "config": cfg.__dict__,
        "tracker": cfg.tracker,
        "probe_error_px": float(np.linalg.norm(probe_err.reshape(len(probe_rows), -1, 2), axis=-1).mean()),
        "models": {
            n: {"checkpoint": str(c), "imagination": imagination_report(m, data, phase0, seed=0)}
            for n, c, (m, _) in zip(names, checkpoints, loaded, strict=True)
        },
        "samples": per_model,
    }
    for metric in METRICS:
        report[metric] = {n: _summary(per_model[n][metric]) for n in names}
    if len(names) == 2:
        a, b = names
        report["t_test"] = {
            m: {"a": a, "b": b, **paired_t_test(np.array(per_model[a][m]), np.array(per_model[b][m]))} for m in METRICS
        }
    return report


def rollout_markdown(report: dict) -> str:
    """A table row per task and model, then the t-tests (a single-task report or a multi-task one)."""
    from vtdata.eval.report import by_task, markdown_table

    per_task = by_task(report)
    rows = []
    for task, one in per_task.items():
        for name in one["models"]:
            cells = [str(task), name]
            for m in METRICS:
                s = one[m][name]
                cells.append(f"{s['mean']:.3f} ± {s['std']:.3f} (n={s['n']})")
            rows.append(cells)
    segs = sum(one["segments"] for one in per_task.values())
    text = f"# eval-rollouts: {', '.join(map(str, per_task))} ({segs} segments, lower is better)\n\n"
    text += markdown_table(["task", "model", "object permanence", "causal compliance"], rows)
    for task, one in per_task.items():
        for m, t in one.get("t_test", {}).items():
            text += (
                f"\nPaired t-test, {task}, {m}: {t['a']} - {t['b']} = {t['mean_difference']:.3f}, "
                f"t = {t['t']:.2f}, p = {t['p']:.3g}\n"
            )
        text += f"\nProbe error on {task}'s held-out real latents: {one['probe_error_px']:.1f} px\n"
        for name, model in one["models"].items():
            text += "\n" + "\n".join(report_lines(model.get("imagination", {}), f"{task}, {name}")) + "\n"
    return text
