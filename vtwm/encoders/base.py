"""The frame-encoder interface: images in, latent tokens out (and back, where there is a decoder)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch


@runtime_checkable
class FrameEncoder(Protocol):
    """Encodes RGB frames into latent tokens.

    ``identity`` names the encoder and its weights; it keys the latent cache, so two encoders with
    the same identity must give the same latents.
    """

    @property
    def identity(self) -> str:
        """Names the encoder and its weights."""
        ...

    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        """``(B, H, W, 3)`` uint8 frames -> ``(B, S, D)`` float32 tokens."""
        ...


@runtime_checkable
class FrameDecoder(Protocol):
    """Turns latent tokens back into frames (to look at imagined futures)."""

    def decode(self, tokens: torch.Tensor) -> torch.Tensor:
        """``(B, S, D)`` tokens -> ``(B, H, W, 3)`` uint8 frames."""
        ...
