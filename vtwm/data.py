"""World-model training data: latent episodes at 6 Hz and the random windows cut from them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from vtwm.model import ConfigError


@dataclass
class LatentEpisodes:
    """Latent sequences at 6 Hz, one entry per episode.

    Attributes:
        vision: Per episode ``(T, Sv, Dv)`` float32.
        actions: Per episode ``(T, A, action_dim)``: the actions taken after each step.
        tactile: Per episode ``(T, St, Dt)`` float32 (empty for a vision-only dataset).
        identity: The encoders' identity (kept in checkpoints).
        groups: Per entry, the recorded episode it comes from (several 6 Hz phases of one recording
            share it); the train/validation split keeps a group together. Empty: one group each.
        tactile_frames: Per episode ``(T, F, [2,] H, W, 3)`` uint8: the tactile encoder's inputs, for
            fine-tuning it (empty otherwise).
        frames: Per episode ``(T,)``: the cache row (recorded frame, all episodes back to back) of
            each step, to line steps up with recorded ground truth (empty when not from a cache).
        sources: Per entry, which of the concatenated datasets it comes from (see :meth:`concat`;
            empty: all from one); ``frames`` index that dataset's rows.
    """

    vision: list[np.ndarray]
    actions: list[np.ndarray]
    tactile: list[np.ndarray] = field(default_factory=list)
    identity: str = "unknown"
    groups: list[int] = field(default_factory=list)
    tactile_frames: list[np.ndarray] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)
    sources: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.vision)

    @classmethod
    def concat(cls, parts: list[LatentEpisodes]) -> LatentEpisodes:
        """Several datasets' episodes as one (a multi-task training set). They must come from the same
        encoders; groups stay apart, and ``sources`` records each entry's part."""
        if not parts:
            raise ConfigError("concat needs at least one set of episodes")
        identities = sorted({p.identity for p in parts})
        if len(identities) > 1:
            raise ConfigError(
                f"the datasets were encoded by different encoders ({len(identities)} identities: "
                + "; ".join(identities)
                + "); train one set on all of them (`vtdata train-encoder DIR1 DIR2 ...`) and encode each with it"
            )
        if len({bool(p.tactile) for p in parts}) > 1 or len({bool(p.tactile_frames) for p in parts}) > 1:
            raise ConfigError("the datasets' caches differ in what they hold (tactile latents or frames)")
        out = cls([], [], [], identity=parts[0].identity)
        offset = 0
        for i, part in enumerate(parts):
            groups = part.groups if part.groups else list(range(len(part)))
            out.vision += part.vision
            out.actions += part.actions
            out.tactile += part.tactile
            out.tactile_frames += part.tactile_frames
            out.frames += part.frames
            out.groups += [g + offset for g in groups]
            out.sources += [i] * len(part)
            offset += max(groups, default=-1) + 1
        return out

    def of_source(self, entries: list[int], source: int) -> list[int]:
        """Those of ``entries`` that come from part ``source``."""
        return [e for e in entries if (self.sources[e] if self.sources else 0) == source]

    def split(self, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
        """Train and validation entry indices, split by recorded episode (validation gets at least one
        episode when asked for and there are two or more)."""
        groups = np.asarray(self.groups if self.groups else range(len(self)))
        unique = np.unique(groups)
        order = np.random.default_rng(seed).permutation(unique)
        n_val = round(val_fraction * len(unique))
        if val_fraction > 0 and len(unique) > 1:
            n_val = max(1, n_val)
        val = np.isin(groups, order[:n_val])
        return np.flatnonzero(~val).tolist(), np.flatnonzero(val).tolist()

    def statistics(
        self, entries: list[int], per_token: tuple[str, ...] = ()
    ) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Per-channel ``(mean, std)`` of the actions, vision and tactile latents of ``entries``
        (what :meth:`vtwm.model.WorldModel.set_normalization` takes). For the streams in
        ``per_token`` (``WMConfig.token_norm``), each token's mean ``(S, D)`` and the channel's std
        about those means, repeated over the tokens ``(S, D)``."""
        entries = entries or list(range(len(self)))
        parts = {"action": self.actions, "vision": self.vision}
        if self.tactile:
            parts["tactile"] = self.tactile
        out = {}
        for name, arrays in parts.items():
            if name in per_token:
                x = np.concatenate([np.asarray(arrays[e]) for e in entries])  # (N, S, D)
                mean = x.mean(0)  # (S, D)
                std = np.sqrt(((x - mean) ** 2).mean(axis=(0, 1)))  # (D,): the spread about each token's mean
                out[name] = (
                    torch.from_numpy(mean).float(),
                    torch.from_numpy(np.broadcast_to(std, mean.shape).copy()).float(),
                )
                continue
            x = np.concatenate([np.asarray(arrays[e]).reshape(-1, arrays[e].shape[-1]) for e in entries])
            out[name] = (torch.from_numpy(x.mean(0)).float(), torch.from_numpy(x.std(0)).float())
        return out

    def windows(
        self, episodes: list[int], length: int, count: int, generator: torch.Generator
    ) -> dict[str, torch.Tensor]:
        """``count`` random windows of ``length`` frames from ``episodes`` (each long enough)."""
        usable = [e for e in episodes if self.vision[e].shape[0] >= length]
        if not usable:
            raise ConfigError(f"no episode has {length} frames at 6 Hz; record longer episodes or shorten the context")
        pick = torch.randint(len(usable), (count,), generator=generator).tolist()
        out: dict[str, list[np.ndarray]] = {"vision": [], "actions": [], "tactile": [], "tactile_frames": []}
        for i in pick:
            e = usable[i]
            start = int(torch.randint(self.vision[e].shape[0] - length + 1, (1,), generator=generator))
            out["vision"].append(self.vision[e][start : start + length])
            out["actions"].append(self.actions[e][start : start + length])
            if self.tactile:
                out["tactile"].append(self.tactile[e][start : start + length])
            if self.tactile_frames:
                out["tactile_frames"].append(self.tactile_frames[e][start : start + length])
        batch = {k: torch.from_numpy(np.stack(v)) for k, v in out.items() if v}
        return {k: v if k == "tactile_frames" else v.float() for k, v in batch.items()}  # frames stay uint8
