"""Is a world model better than doing nothing, and does it listen to its actions?

On held-out 6 Hz sequences, a model imagines ``max(horizons)`` steps from ``context`` true frames
under the recorded actions. Reported per horizon h:

- ``l1``: mean absolute error of the imagined vision latents against the true ones;
- ``copy_last_l1``: the same for the baseline that repeats the last context frame (a model that
  learned nothing scores about this);
- ``action_sensitivity``: how far the imagined latents move when the action sequences are shuffled
  across the samples (each sample imagines under another's actions), relative to how far the true
  latents moved from the last context frame. A model that ignores its actions scores about 0;
- ``touch_sensitivity`` (models with touch only): the same when the context's tactile latents are
  shuffled across the samples instead (each sample imagines its own future under its own actions
  while feeling another's fingertips). A model that ignores touch scores about 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from vtwm.data import LatentEpisodes
from vtwm.model import WorldModel

HORIZONS = (1, 3, 6, 12)


@dataclass
class Segment:
    """One held-out sample: ``entry`` of the data, imagined from step ``start``."""

    entry: int
    start: int


def segments(data: LatentEpisodes, entries: list[int], length: int, count: int, seed: int) -> list[Segment]:
    """Up to ``count`` random segments of ``length`` steps from ``entries`` (the same for every model)."""
    usable = [e for e in entries if len(data.vision[e]) >= length]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count if usable else 0):
        e = usable[int(rng.integers(len(usable)))]
        out.append(Segment(e, int(rng.integers(len(data.vision[e]) - length + 1))))
    return out


@torch.no_grad()
def imagine(
    model: WorldModel,
    data: LatentEpisodes,
    seg: Segment,
    context: int,
    horizon: int,
    actions: np.ndarray,
    touch: Segment | None = None,
) -> np.ndarray:
    """Imagined vision latents ``(horizon, Sv, Dv)`` of one segment under ``actions`` ``(context - 1 + horizon, A, 8)``,
    feeling the context's tactile latents of ``touch`` (another segment) instead of its own where given."""
    vision = torch.from_numpy(np.asarray(data.vision[seg.entry][seg.start : seg.start + context]))
    tactile = None
    if model.config.use_tactile:
        felt = touch or seg
        tactile = torch.from_numpy(np.asarray(data.tactile[felt.entry][felt.start : felt.start + context]))
    return model.rollout(vision, torch.from_numpy(actions)[None], tactile, cached=True)[0][0].numpy()


def imagination_report(
    model: WorldModel,
    data: LatentEpisodes,
    entries: list[int],
    horizons: tuple[int, ...] = HORIZONS,
    context: int = 1,
    samples: int = 64,
    seed: int = 0,
) -> dict:
    """``l1``, ``copy_last_l1``, ``action_sensitivity`` and, for a model with touch, ``touch_sensitivity``
    per horizon (see the module docstring), over ``samples`` segments of ``entries``; empty when no
    entry is long enough."""
    horizon = max(horizons)
    segs = segments(data, entries, context + horizon, samples, seed)
    if len(segs) < 2:
        return {}
    model = model.eval()
    recorded = [np.asarray(data.actions[s.entry][s.start : s.start + context - 1 + horizon]) for s in segs]
    order = np.roll(np.arange(len(segs)), 1)  # every sample takes its neighbour's actions: none keeps its own
    feels = model.config.use_tactile
    err, copy, moved, felt, change = (np.zeros((len(segs), horizon)) for _ in range(5))
    for i, seg in enumerate(segs):
        true = np.asarray(data.vision[seg.entry][seg.start : seg.start + context + horizon])  # (C + H, Sv, Dv)
        last = true[context - 1]
        imagined = imagine(model, data, seg, context, horizon, recorded[i])
        shuffled = imagine(model, data, seg, context, horizon, recorded[order[i]])
        future = true[context:]
        err[i] = np.abs(imagined - future).mean(axis=(1, 2))
        copy[i] = np.abs(last[None] - future).mean(axis=(1, 2))
        moved[i] = np.abs(shuffled - imagined).mean(axis=(1, 2))
        if feels:
            touched = imagine(model, data, seg, context, horizon, recorded[i], touch=segs[order[i]])
            felt[i] = np.abs(touched - imagined).mean(axis=(1, 2))
        change[i] = np.abs(future - last[None]).mean(axis=(1, 2))
    out: dict = {"samples": len(segs), "context": context, "horizons": {}}
    for h in horizons:
        k = h - 1
        true_change = max(change[:, k].mean(), 1e-12)
        out["horizons"][str(h)] = {
            "l1": float(err[:, k].mean()),
            "copy_last_l1": float(copy[:, k].mean()),
            "action_sensitivity": float(moved[:, k].mean() / true_change),
        }
        if feels:
            out["horizons"][str(h)]["touch_sensitivity"] = float(felt[:, k].mean() / true_change)
    return out


def report_lines(report: dict, name: str = "model") -> list[str]:
    """A short table of :func:`imagination_report` (one line per horizon)."""
    if "samples" not in report:  # an empty report, perhaps labelled with its split
        return [f"{name}: no held-out sequence long enough to score"]
    lines = [f"{name} on {report['samples']} held-out segments (context {report['context']}):"]
    for h, row in report["horizons"].items():
        verdict = "beats" if row["l1"] < row["copy_last_l1"] else "worse than"
        touch = f", touch sensitivity {row['touch_sensitivity']:.3f}" if "touch_sensitivity" in row else ""
        lines.append(
            f"  h={h:>2}: L1 {row['l1']:.4f} vs copy-last {row['copy_last_l1']:.4f} ({verdict} copy-last); "
            f"action sensitivity {row['action_sensitivity']:.3f}{touch}"
        )
    return lines
