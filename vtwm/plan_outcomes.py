"""Planner outcomes: CEM's candidate plans run in the true simulator, to train a world model where a
planner needs it precise.

Demonstrations show a model one action sequence per start state; a planner asks it to tell apart
dozens of nearby ones. A record here holds, from one start state, the one-frame context a planner's
imagination starts from (its vision and tactile latents), ``P`` candidate action sequences of ``H``
steps, the vision latent of the frame each candidate really ended in, and the goal latent it was
planned towards. ``vtdata eval-ranking --save-outcomes`` writes them (from seeds apart from the trials');
``train-wm --plan-outcomes`` adds :func:`plan_losses` to the training objective:

- ``plan_vision``: L1 between the imagined last frame (rolled out ``H`` steps from the one context
  frame as a planner imagines it, the cached rollout, with gradients through every step) and the true one;
- ``plan_rank``: a pairwise logistic loss on the goal cost (L2 of last frame to goal): for every pair
  of candidates of one record, the one that really ended nearer the goal should cost less in
  imagination (differences scaled by the record's spread of true costs).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch.nn import functional as F  # noqa: N812

from vtwm.errors import VtwmError
from vtwm.model import WorldModel

FORMAT = 1  # the saved file's layout


class PlanOutcomesError(VtwmError, ValueError):
    """Planner outcomes that cannot be used: unreadable, mismatched shapes or encoders."""


@dataclass
class PlanOutcomes:
    """``R`` records of ``P`` candidates each.

    Attributes:
        vision: Start vision latents ``(R, Sv, Dv)``.
        tactile: Start tactile latents ``(R, St, Dt)``, or None (recorded without touch).
        actions: Candidate action chunks, in dataset units ``(R, P, H, A, 8)``.
        final: Vision latent of each candidate's true last frame ``(R, P, Sv, Dv)``.
        goal: Goal vision latent of each record ``(R, Sv, Dv)``.
        seeds: Trial seed of each record ``(R,)`` (validation splits by seed).
        identity: The encoders' identity (the latent cache's), which a model must be trained on.
    """

    vision: torch.Tensor
    tactile: torch.Tensor | None
    actions: torch.Tensor
    final: torch.Tensor
    goal: torch.Tensor
    seeds: torch.Tensor
    identity: str

    def __post_init__(self) -> None:
        r, p = self.actions.shape[:2]
        checks = {"vision": (self.vision, 3, r), "final": (self.final, 4, r), "goal": (self.goal, 3, r),
                  "seeds": (self.seeds, 1, r)}  # fmt: skip
        if self.tactile is not None:
            checks["tactile"] = (self.tactile, 3, r)
        bad = [f"{k} {tuple(v.shape)}" for k, (v, dims, n) in checks.items() if v.ndim != dims or v.shape[0] != n]
        if self.actions.ndim != 5 or self.final.shape[1] != p or self.final.shape[2:] != self.vision.shape[1:]:
            bad.append(f"actions {tuple(self.actions.shape)} / final {tuple(self.final.shape)}")
        if bad:
            raise PlanOutcomesError(
                f"planner outcomes of {r} records of {p} candidates must hold vision (R, Sv, Dv), tactile (R, St, Dt), "
                f"actions (R, P, H, A, 8), final (R, P, Sv, Dv), goal (R, Sv, Dv), seeds (R,); got " + ", ".join(bad)
            )

    def __len__(self) -> int:
        return self.actions.shape[0]

    def save(self, path: Path) -> None:
        torch.save({"format": FORMAT, "identity": self.identity, **self.tensors()}, path)

    def tensors(self) -> dict[str, torch.Tensor]:
        out = {"vision": self.vision, "actions": self.actions, "final": self.final, "goal": self.goal,
               "seeds": self.seeds}  # fmt: skip
        if self.tactile is not None:
            out["tactile"] = self.tactile
        return out

    @classmethod
    def load(cls, paths: list[Path]) -> PlanOutcomes:
        """Several files (e.g. one per task) as one set; they must share encoders and shapes."""
        if not paths:
            raise PlanOutcomesError("no planner-outcome files given")
        parts = []
        for path in paths:
            try:
                raw = torch.load(path, map_location="cpu", weights_only=True)
            except (OSError, RuntimeError, EOFError) as exc:
                raise PlanOutcomesError(f"can't read planner outcomes {path}: {exc}") from None
            if not isinstance(raw, dict) or raw.get("format") != FORMAT:
                raise PlanOutcomesError(f"{path} is not a planner-outcome file (format {FORMAT}, from eval-ranking)")
            parts.append((path, cls(raw["vision"], raw.get("tactile"), raw["actions"], raw["final"], raw["goal"],
                                    raw["seeds"], str(raw["identity"]))))  # fmt: skip
        first = parts[0][1]
        for path, part in parts[1:]:
            if part.identity != first.identity:
                raise PlanOutcomesError(
                    f"{path} was encoded by {part.identity}, {parts[0][0]} by {first.identity}: one set of encoders"
                )
            if part.actions.shape[1:] != first.actions.shape[1:] or (part.tactile is None) != (first.tactile is None):
                raise PlanOutcomesError(
                    f"{path} holds candidates {tuple(part.actions.shape[1:])}, {parts[0][0]} "
                    f"{tuple(first.actions.shape[1:])} (and touch must be recorded in all or none)"
                )
        if len(parts) == 1:
            return first
        cat = {k: torch.cat([p.tensors()[k] for _, p in parts]) for k in first.tensors()}
        return cls(cat["vision"], cat.get("tactile"), cat["actions"], cat["final"], cat["goal"], cat["seeds"],
                   first.identity)  # fmt: skip

    def split(self, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
        """Record indices for training and validation, whole trial seeds held out (at least one seed
        for validation when ``val_fraction`` > 0 and there are two or more)."""
        seeds = sorted({int(s) for s in self.seeds})
        g = torch.Generator().manual_seed(seed)
        order = [seeds[i] for i in torch.randperm(len(seeds), generator=g).tolist()]
        n_val = min(len(seeds) - 1, max(1, round(val_fraction * len(seeds)))) if val_fraction > 0 else 0
        held = set(order[:n_val])
        train = [i for i, s in enumerate(self.seeds.tolist()) if s not in held]
        return train, [i for i, s in enumerate(self.seeds.tolist()) if s in held]

    def batch(self, indices: list[int], records: int, candidates: int, g: torch.Generator) -> dict[str, torch.Tensor]:
        """``records`` records from ``indices`` and ``candidates`` of each one's candidates, at random."""
        pick = torch.tensor(indices)[torch.randint(len(indices), (records,), generator=g)]
        p = self.actions.shape[1]
        cand = torch.argsort(torch.rand(records, p, generator=g), dim=1)[:, : min(candidates, p)]  # (B, K)
        rows = pick[:, None]
        out = {
            "plan_vision": self.vision[pick][:, None],  # (B, 1, Sv, Dv)
            "plan_actions": self.actions[rows, cand],  # (B, K, H, A, 8)
            "plan_final": self.final[rows, cand],  # (B, K, Sv, Dv)
            "plan_goal": self.goal[pick],  # (B, Sv, Dv)
        }
        if self.tactile is not None:
            out["plan_tactile"] = self.tactile[pick][:, None]  # (B, 1, St, Dt)
        return out


def rank_loss(imagined: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
    """Pairwise logistic ranking loss of ``imagined`` costs ``(B, K)`` against ``true`` ones: mean over
    ordered pairs (true_i < true_j) of softplus(-(imagined_j - imagined_i) / s), ``s`` each record's std
    of true costs. ln 2 for a model whose costs are all equal; towards 0 as it orders them with margin."""
    scale = true.std(dim=1, keepdim=True).clamp_min(1e-6)[:, :, None]  # (B, 1, 1)
    ahead = (true[:, :, None] < true[:, None, :]).float()  # (B, K, K): i really nearer the goal than j
    margin = (imagined[:, None, :] - imagined[:, :, None]) / scale  # imagined_j - imagined_i
    return (F.softplus(-margin) * ahead).sum() / ahead.sum().clamp_min(1.0)


def plan_losses(model: WorldModel, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``plan_vision`` and ``plan_rank`` (see the module) of a :meth:`PlanOutcomes.batch`."""
    actions = batch["plan_actions"]  # (B, K, H, A, 8)
    b, k = actions.shape[:2]
    vision = batch["plan_vision"].repeat_interleave(k, 0)  # (B*K, 1, Sv, Dv)
    tactile = batch["plan_tactile"].repeat_interleave(k, 0) if "plan_tactile" in batch else None
    # the planner's cached rollout, with gradients through every step
    last = model.imagine(vision, actions.flatten(0, 1), tactile)[0][:, -1].unflatten(0, (b, k))  # (B, K, Sv, Dv)
    final, goal = batch["plan_final"], batch["plan_goal"][:, None]
    imagined = (last - goal).flatten(2).norm(dim=2)  # (B, K)
    true = (final - goal).flatten(2).norm(dim=2)
    return {"plan_vision": F.l1_loss(last, final), "plan_rank": rank_loss(imagined, true)}
