"""NVIDIA's Cosmos image tokenizer (continuous, e.g. CI8x8 / CI16x16), frozen, for the scene camera.

The published checkpoints are TorchScript files ``encoder.jit`` and ``decoder.jit`` (hub ids like
``nvidia/Cosmos-0.1-Tokenizer-CI16x16``). Images go in as ``(B, 3, H, W)`` in ``[-1, 1]`` with H, W
multiples of the compression; the encoder returns the latent ``(B, 16, H/c, W/c)`` (as the first
item of a tuple), read out here as ``H/c * W/c`` tokens of 16 channels.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import torch
from torch.nn import functional as F  # noqa: N812

from vtwm.encoders.pretrained import load_jit, resolve
from vtwm.errors import VtwmError

FILES = ("encoder.jit", "decoder.jit")


class CosmosTokenizer:
    """Frozen Cosmos continuous image tokenizer.

    Args:
        source: Local folder with ``encoder.jit`` / ``decoder.jit``, or a hub id.
        input_hw: Frames are resized to this (height, width) [px], multiples of ``compression``.
        compression: Spatial compression of the checkpoint (8 or 16).
        device: Where the tokenizer runs.
        dtype: Its precision (the checkpoints are trained in bfloat16).
        allow_download: Fetch a hub id that is not in the local cache.
    """

    def __init__(
        self,
        source: str | Path,
        input_hw: tuple[int, int] = (256, 256),
        compression: int = 16,
        device: str = "cpu",
        dtype: torch.dtype = torch.float32,
        allow_download: bool = False,
    ) -> None:
        if input_hw[0] % compression or input_hw[1] % compression:
            raise VtwmError(f"input_hw {input_hw} must be multiples of the compression {compression}")
        folder = resolve(source, FILES, allow_download)
        self.encoder = load_jit(folder, "encoder.jit", device)
        self.decoder = load_jit(folder, "decoder.jit", device)
        self.input_hw, self.compression, self.device, self.dtype = input_hw, compression, device, dtype
        digest = hashlib.sha256((folder / "encoder.jit").read_bytes()).hexdigest()[:12]
        self.identity = f"cosmos:{Path(str(source)).name}:{input_hw[0]}x{input_hw[1]}:{digest}"

    @property
    def grid(self) -> tuple[int, int]:
        return self.input_hw[0] // self.compression, self.input_hw[1] // self.compression

    @torch.no_grad()
    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        """``(B, H, W, 3)`` uint8 -> ``(B, S, 16)`` float32 tokens."""
        x = frames.permute(0, 3, 1, 2).float() / 127.5 - 1.0  # (B, 3, H, W) in [-1, 1]
        x = F.interpolate(x, size=self.input_hw, mode="bilinear", align_corners=False, antialias=True)
        out = self.encoder(x.to(self.device, self.dtype))
        latent = out[0] if isinstance(out, (tuple, list)) else out  # (B, C, h, w)
        if tuple(latent.shape[-2:]) != self.grid:
            raise VtwmError(f"the tokenizer gave a {tuple(latent.shape[-2:])} grid, expected {self.grid}")
        return latent.float().flatten(2).transpose(1, 2).cpu()

    @torch.no_grad()
    def decode(self, tokens: torch.Tensor) -> torch.Tensor:
        """``(B, S, C)`` tokens -> ``(B, H, W, 3)`` uint8 frames at ``input_hw``."""
        h, w = self.grid
        z = tokens.transpose(1, 2).reshape(tokens.shape[0], -1, h, w).to(self.device, self.dtype)
        out = self.decoder(z)
        img = out[0] if isinstance(out, (tuple, list)) else out
        return ((img.float().clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8).permute(0, 2, 3, 1).cpu()
