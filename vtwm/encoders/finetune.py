"""Fine-tuning the tactile encoder inside world-model training (the paper fine-tunes Sparsh).

The online encoder turns a window's tactile frames into the latents the predictor reads, with
gradients; an exponential moving average of it gives the targets the predictor is scored against,
without gradients (as in JEPA-style latent prediction, so the encoder cannot collapse the loss by
mapping every frame to one latent). One encoder serves all sensors; per-sensor objects may differ
only in buffers (Sparsh subtracts each sensor's own background) and share the trained module.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import torch
from torch import nn

from vtwm.encoders.base import FrameEncoder
from vtwm.errors import VtwmError


def trainable_module(encoder: object) -> nn.Module:
    """The ``nn.Module`` holding an encoder's weights (the encoder itself, or its ``model``)."""
    if isinstance(encoder, nn.Module):
        return encoder
    module = getattr(encoder, "model", None)
    if not isinstance(module, nn.Module):
        raise VtwmError(f"{type(encoder).__name__} holds no torch module to fine-tune (neither it nor .model is one)")
    return module


class TactileFinetuner(nn.Module):
    """Online tactile encoder plus its moving-average target copy.

    Args:
        encoders: One encoder per sensor, in the cache's sensor order, sharing one trainable module.
        momentum: Target update ``target = m * target + (1 - m) * online`` after each step, in [0, 1).
        pairs: The encoder takes frame pairs ``(2, H, W, 3)`` (Sparsh) instead of single frames.
    """

    def __init__(self, encoders: Sequence[FrameEncoder], momentum: float = 0.99, pairs: bool = False) -> None:
        super().__init__()
        if not encoders:
            raise VtwmError("TactileFinetuner needs one encoder per tactile sensor, got none")
        if not 0.0 <= momentum < 1.0:
            raise VtwmError(f"momentum must be in [0, 1), got {momentum}")
        modules = {id(trainable_module(e)): trainable_module(e) for e in encoders}
        if len(modules) != 1:
            raise VtwmError(f"the sensors' encoders must share one module to fine-tune, got {len(modules)}")
        self.encoders, self.momentum, self.pairs = list(encoders), momentum, pairs
        self.online = next(iter(modules.values()))
        with torch.no_grad():  # (TorchScript modules copy their weights as autograd ops otherwise)
            self.targets = copy.deepcopy(self.encoders)  # one deepcopy: the copies share one target module
        self.target = trainable_module(self.targets[0])
        for p in self.target.parameters():
            p.requires_grad_(False)

    def _encode(self, encoders: list[FrameEncoder], frames: torch.Tensor) -> torch.Tensor:
        b, t, f = frames.shape[:3]
        if f != len(encoders):
            raise VtwmError(f"frames have {f} sensors, the finetuner has {len(encoders)} encoders")
        per_sensor = []
        for i, enc in enumerate(encoders):
            x = frames[:, :, i].flatten(0, 1)  # (B*T, [2,] H, W, 3)
            tokens = enc.encode(x)  # (B*T, S, D)
            per_sensor.append(tokens.view(b, t, *tokens.shape[1:]))
        return torch.cat(per_sensor, dim=2)  # (B, T, F*S, D)

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(B, T, F, [2,] H, W, 3)`` uint8 -> (online latents with gradients, target latents), each
        ``(B, T, F*S, D)``."""
        expected = 7 if self.pairs else 6
        if frames.dim() != expected:
            raise VtwmError(
                f"tactile frames must be (B, T, F{', 2' if self.pairs else ''}, H, W, 3), got {tuple(frames.shape)}"
            )
        online = self._encode(self.encoders, frames)
        with torch.no_grad():
            target = self._encode(self.targets, frames)
        return online, target

    @torch.no_grad()
    def update_target(self) -> None:
        """Move the target weights towards the online ones."""
        for t, o in zip(self.target.parameters(), self.online.parameters(), strict=True):
            t.mul_(self.momentum).add_(o.detach(), alpha=1.0 - self.momentum)
