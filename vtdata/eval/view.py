"""``eval-rollouts --view``: imagined vs real rollouts of the held-out segments, decoded, in Rerun."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from vtdata.dataset.reader import VtDataset
from vtdata.eval.report import by_task
from vtdata.eval.rollouts import RolloutEvalConfig, first_phases, imagine, segments
from vtdata.learning.cache import cache_specs, load_caches
from vtdata.learning.encoders import scene_decoder


def view_rollouts(
    checkpoints: list[Path], names: list[str], report: dict, cfg: RolloutEvalConfig, save: Path | None, limit: int = 4
) -> None:
    """Decode the first ``limit`` held-out segments, real and imagined, for every checkpoint."""
    from viz.blueprint import rollouts_blueprint
    from viz.rollout import log_rollout
    from viz.sinks import open_recording
    from vtwm.checkpoint import load_model

    roots = [Path(d) for d in report.get("datasets", [report.get("dataset")])]
    decoder = scene_decoder(
        VtDataset(roots[0]), cache_specs(roots[0])["vision"], "showing imagined frames"
    )  # the datasets share their encoders
    models = [load_model(c)[0] for c in checkpoints]
    data = load_caches(roots, use_tactile=any(m.config.use_tactile for m in models))
    episodes = {g for one in by_task(report).values() for g in one["episodes"]}
    held_out = [e for e in range(len(data)) if data.groups[e] in episodes]
    segs = segments(data, first_phases(data, held_out), cfg)
    rec, _ = open_recording("eval-rollouts", "eval-rollouts", rollouts_blueprint(names), save=save)
    offset = 0
    with torch.no_grad():
        for entry, start in segs[:limit]:
            c, h = cfg.context, cfg.horizon
            real = decoder.decode(torch.from_numpy(data.vision[entry][start + c : start + c + h]))
            for name, model in zip(names, models, strict=True):
                pred = decoder.decode(torch.from_numpy(imagine(model, data, entry, start, cfg)))
                log_rollout(np.asarray(pred), np.asarray(real), 6.0, offset, f"rollout/{name}", recording=rec)
            offset += h
    rec.flush()


def view_plans(traces: dict[str, list[dict]], dataset: Path, save: Path | None) -> None:
    """Each model's first plan per trial: the imagined frames beside what the execution then showed
    (both decoded from vision latents, so they look alike where the model was right)."""
    from viz.blueprint import rollouts_blueprint
    from viz.rollout import log_rollout
    from viz.sinks import open_recording

    decoder = scene_decoder(VtDataset(dataset), cache_specs(dataset)["vision"], "showing imagined frames")
    rec, _ = open_recording("eval-plan", "eval-plan", rollouts_blueprint(list(traces)), save=save)
    with torch.no_grad():
        for name, trials in traces.items():
            offset = 0
            for trial in trials:
                n = len(trial["real"])
                if not n:
                    continue
                pred = decoder.decode(trial["imagined"][:n])
                real = decoder.decode(torch.stack(trial["real"]))
                log_rollout(np.asarray(pred), np.asarray(real), 6.0, offset, f"rollout/{name}", recording=rec)
                offset += n
    rec.flush()


def view_policy_rollouts(report: dict, save: Path | None) -> int:
    """The rollout videos of an eval-policy report (``--videos``), one view per rollout, each with its
    policy, seed, outcome and length; spawns the viewer, or writes ``save`` (.rrd). Returns the count."""
    from viz.sinks import close_recording, open_recording
    from viz.videos import RolloutVideo, log_videos, videos_blueprint

    videos = []
    for name, model in report["models"].items():
        for k, path in enumerate(sorted(model["videos"], key=lambda p: int(Path(p).stem.rsplit("_", 1)[-1]))):
            row = model["per_episode"][k]  # LeRobot renders the first episodes, in seed order
            outcome = "success" if row["success"] else "failure"
            text = f"{name}, seed {row['seed']}: {outcome} after {row['length']} steps"
            videos.append(RolloutVideo(f"{name.replace('/', '_')}/seed_{row['seed']}", Path(path), text))
    rec, _ = open_recording("eval-policy", f"eval-policy {report['task']}", videos_blueprint(videos), save=save)
    log_videos(rec, videos)
    close_recording(rec, save is not None)
    return len(videos)
