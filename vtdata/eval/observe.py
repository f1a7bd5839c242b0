"""From a running simulation back to a trained model's latents: the encoders and environment a
checkpoint was trained with, rebuilt from its dataset."""

from __future__ import annotations

import json
from collections import deque
from pathlib import Path

import numpy as np
import torch

from teleop.env import Frame
from teleop.env_config import EnvConfig
from vtdata.dataset.reader import VtDataset, dataset_for_task, is_dataset
from vtdata.errors import VtdataError
from vtdata.learning.cache import cache_info
from vtdata.learning.encoders import PAIR_GAP, scene_encoder, tactile_encoders
from vtwm.encoders.base import FrameEncoder


def dataset_env_config(root: Path, render_tactile: bool = True) -> EnvConfig:
    """The recording's simulation settings, so live frames match the data."""
    return VtDataset(root).env_config(render_tactile=render_tactile)


def checkpoint_datasets(path: Path, checkpoint: dict, dataset: Path | list[Path] | None = None) -> list[Path]:
    """The datasets a checkpoint was trained on, in training order: ``dataset`` if given, else those
    ``train-wm`` recorded."""
    if dataset:
        roots = [Path(d) for d in (dataset if isinstance(dataset, list) else [dataset])]
    else:
        roots = [Path(d) for d in checkpoint.get("meta", {}).get("datasets", [])]
    missing = [str(r) for r in roots if not is_dataset(r)]
    if not roots or missing:
        raise VtdataError(
            f"can't find the dataset(s) {path} was trained on ({', '.join(missing) or 'none recorded'}); "
            "pass --dataset DIR [DIR ...]"
        )
    return roots


def checkpoint_dataset(
    path: Path, checkpoint: dict, dataset: Path | list[Path] | None = None, task: str | None = None
) -> Path:
    """The checkpoint's training dataset of ``task`` (a multi-task model has one per task), else its
    first: a held-out task is observed with the encoders and cameras the model was trained with."""
    roots = checkpoint_datasets(path, checkpoint, dataset)
    return (dataset_for_task(roots, task) if task is not None else None) or roots[0]


def cache_identity(root: Path) -> str:
    """The identity of the encoders ``root``'s latent cache was made with (what a checkpoint records)."""
    return json.dumps(cache_info(root)["identities"], sort_keys=True)


class LiveEncoder:
    """Encodes live frames the way the checkpoint's training data were encoded.

    Args:
        root: The dataset the checkpoint was trained on (its encoders and latent cache).
        checkpoint: The loaded checkpoint (see :func:`vtwm.checkpoint.load_model`); its tuned tactile
            encoder, if any, replaces the dataset's.
    """

    def __init__(self, root: Path, checkpoint: dict) -> None:
        info = cache_info(root)
        identity = cache_identity(root)
        if checkpoint["encoder_identity"] != identity:
            raise VtdataError(
                f"the checkpoint was trained on latents of {checkpoint['encoder_identity']}, but {root}'s current "
                f"cache is {identity}; evaluate with the dataset it was trained on (or re-encode it as then)"
            )
        dataset = VtDataset(root)
        specs = info["specs"]
        self.scene = scene_encoder(dataset, specs["vision"])
        self.use_tactile = bool(checkpoint["model_config"]["use_tactile"])
        self.fingers = dataset.fingers  # the order of the cache's tactile tokens
        self.tactile: list[FrameEncoder] = []
        self.pairs = False
        if self.use_tactile:
            self.tactile, self.pairs = tactile_encoders(dataset, specs["tactile"])
            if checkpoint.get("tactile_encoder") is not None:  # fine-tuned with the predictor
                from vtwm.encoders.finetune import trainable_module

                tuned = checkpoint["tactile_encoder"]
                online = {k.removeprefix("online."): v for k, v in tuned.items() if k.startswith("online.")}
                trainable_module(self.tactile[0]).load_state_dict(online)
        self._history: deque[dict[str, np.ndarray]] = deque(maxlen=PAIR_GAP + 1)

    def reset(self) -> None:
        """Forget earlier frames (the pair encoder's look-back)."""
        self._history.clear()

    @torch.no_grad()
    def encode(self, frame: Frame) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Vision ``(Sv, Dv)`` and tactile ``(St, Dt)`` latents of one frame (call it every control step,
        so frame pairs reach ``PAIR_GAP`` frames back)."""
        if frame.scene is None:
            raise VtdataError("the environment renders no scene camera; planning needs render_camera=True")
        vision = self.encode_scene(frame.scene)
        self._history.append(frame.tactile)
        if not self.use_tactile:
            return vision, None
        return vision, self._tactile_tokens([frame.tactile], [self._history[0]])[0]

    @torch.no_grad()
    def encode_touch(self, frame: Frame) -> torch.Tensor:
        """Tactile latents ``(St, Dt)`` of one frame on its own (a goal frame), the earlier frames left
        as they are; a pair encoder sees the frame paired with itself (no motion)."""
        return self.encode_touch_batch([frame.tactile])[0]

    @torch.no_grad()
    def encode_touch_batch(self, frames: list[dict[str, np.ndarray]]) -> torch.Tensor:
        """Tactile latents ``(P, St, Dt)`` of ``P`` frames' fingertip images (finger name -> ``(H, W, 3)``),
        each on its own as :meth:`encode_touch` does (the oracle's candidates' last frames)."""
        if not self.use_tactile:
            raise VtdataError("the checkpoint has no tactile stream: it was trained without touch (V-WM)")
        return self._tactile_tokens(frames, frames)  # a pair encoder sees each frame with itself: no motion

    def _tactile_tokens(self, now: list[dict[str, np.ndarray]], earlier: list[dict[str, np.ndarray]]) -> torch.Tensor:
        """``(P, St, Dt)``: each of ``P`` frames' finger images encoded (with ``earlier``'s for a pair
        encoder), in cache order."""
        tokens = []
        for finger, enc in zip(self.fingers, self.tactile, strict=True):
            x = np.stack([f[finger] for f in now])  # (P, H, W, 3)
            if self.pairs:
                x = np.stack([np.stack([f[finger] for f in earlier]), x], axis=1)  # (P, 2, H, W, 3)
            tokens.append(enc.encode(torch.from_numpy(np.ascontiguousarray(x))).cpu())  # (P, S_f, Dt)
        return torch.cat(tokens, dim=1)

    def encode_scene(self, image: np.ndarray) -> torch.Tensor:
        """Vision latents ``(Sv, Dv)`` of one RGB image ``(H, W, 3)`` (a goal image)."""
        with torch.no_grad():
            return self.scene.encode(torch.from_numpy(np.ascontiguousarray(image)[None]))[0].cpu()
