"""The offline default encoder: a small convolutional autoencoder trained on the dataset's own frames.

Frames are resized to ``input_hw``, encoded by stride-2 convolutions into a ``(h, w, latent_dim)`` grid
(``h = H / 2**levels``), read out as ``h * w`` tokens; the decoder mirrors it, so imagined latents can be
looked at. ``identity`` hashes the weights, so a retrained encoder gets a new latent cache.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812
from tqdm import tqdm

from vtwm.errors import InvalidWeights, VtwmError, WeightsNotFound
from vtwm.weights import load_weights, require_keys

logger = logging.getLogger(__name__)

METRIC_LOSSES = ("linear", "log", "rank")
RANK_MIN_GAP = 0.01  # [state units, m]: triplets whose two distances differ by less are not ranked
RANK_TEMPERATURE = 0.05  # of the mean latent distance: the logistic ranking loss's scale
LOG_MIN_DISTANCE = 2e-3  # [state units, m]: closer pairs are left out of the log loss
NEIGHBOUR_POOL = 16  # with ``neighbours``: a batch's neighbours of a frame come from its this many nearest states


@dataclass
class ConvAEConfig:
    """Autoencoder settings.

    Attributes:
        input_hw: Frames are resized to this (height, width) [px]; both divisible by ``2**levels``.
        latent_dim: Channels of a latent token.
        base: Channels of the first convolution (doubling per level, at most 8x).
        levels: Stride-2 stages (the token grid is ``input_hw / 2**levels``).
    """

    input_hw: tuple[int, int] = (64, 96)
    latent_dim: int = 16
    base: int = 16
    levels: int = 4

    def __post_init__(self) -> None:
        self.input_hw = (int(self.input_hw[0]), int(self.input_hw[1]))
        step = 2**self.levels
        if self.input_hw[0] % step or self.input_hw[1] % step:
            raise VtwmError(f"input_hw {self.input_hw} must be divisible by 2**levels = {step}")
        if self.latent_dim < 1 or self.base < 1 or self.levels < 1:
            raise VtwmError("latent_dim, base and levels must be >= 1")

    @property
    def grid(self) -> tuple[int, int]:
        return self.input_hw[0] // 2**self.levels, self.input_hw[1] // 2**self.levels

    @property
    def tokens(self) -> int:
        return self.grid[0] * self.grid[1]


def _resized(x: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
    """``(B, 3, H, W)`` images in [0, 1] at ``hw`` (bilinear, antialiased): the autoencoder's one resize."""
    if tuple(x.shape[-2:]) == tuple(hw):
        return x
    return F.interpolate(x, size=hw, mode="bilinear", align_corners=False, antialias=True)


def resize_frames(frames: np.ndarray, hw: tuple[int, int], batch: int = 256) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 frames at ``hw`` ``(N, h, w, 3)`` uint8, resized as the autoencoder resizes
    its input (bilinear, antialiased; to the nearest level), so frames kept for training take the memory
    of the model's input size, not of the camera's."""
    size = (int(hw[0]), int(hw[1]))
    if tuple(frames.shape[1:3]) == size:
        return frames
    out = np.empty((len(frames), *size, 3), dtype=np.uint8)
    for i in range(0, len(frames), batch):
        x = torch.from_numpy(np.ascontiguousarray(frames[i : i + batch])).permute(0, 3, 1, 2).float() / 255.0
        x = _resized(x, size)
        out[i : i + batch] = (x.clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1).numpy()
    return out


class ConvAutoencoder(nn.Module):
    """Encoder and decoder of one camera (or one kind of tactile image).

    Args:
        config: Architecture.
        name: What it encodes (``scene``, ``tactile``), part of its identity.
    """

    def __init__(self, config: ConvAEConfig, name: str) -> None:
        super().__init__()
        self.config, self.name = config, name
        chans = [3] + [config.base * min(2**i, 8) for i in range(config.levels)]
        enc: list[nn.Module] = []
        for cin, cout in itertools.pairwise(chans):
            enc += [nn.Conv2d(cin, cout, 4, stride=2, padding=1), nn.GELU()]
        enc.append(nn.Conv2d(chans[-1], config.latent_dim, 1))
        self.encoder = nn.Sequential(*enc)
        dec: list[nn.Module] = [nn.Conv2d(config.latent_dim, chans[-1], 1), nn.GELU()]
        rev = chans[::-1]
        for cin, cout in itertools.pairwise(rev):
            dec += [nn.ConvTranspose2d(cin, cout if cout != 3 else config.base, 4, stride=2, padding=1), nn.GELU()]
        dec.append(nn.Conv2d(config.base, 3, 3, padding=1))
        self.decoder = nn.Sequential(*dec)

    @property
    def identity(self) -> str:
        """``conv_ae:<name>:<hash of config and weights>``."""
        buf = io.BytesIO()
        torch.save({k: v.cpu() for k, v in self.state_dict().items()}, buf)
        digest = hashlib.sha256(repr(asdict(self.config)).encode() + buf.getvalue()).hexdigest()[:12]
        return f"conv_ae:{self.name}:{digest}"

    def _prepare(self, frames: torch.Tensor) -> torch.Tensor:
        return _resized(frames.permute(0, 3, 1, 2).float() / 255.0, self.config.input_hw)  # (B, 3, h, w)

    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        """``(B, H, W, 3)`` uint8 -> ``(B, S, D)`` tokens."""
        z = self.encoder(self._prepare(frames))  # (B, D, h, w)
        return z.flatten(2).transpose(1, 2)

    def decode(self, tokens: torch.Tensor) -> torch.Tensor:
        """``(B, S, D)`` tokens -> ``(B, h_in, w_in, 3)`` uint8 frames at ``input_hw``."""
        return (self._reconstruct(tokens).clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1)

    def _reconstruct(self, tokens: torch.Tensor) -> torch.Tensor:
        h, w = self.config.grid
        z = tokens.transpose(1, 2).reshape(tokens.shape[0], self.config.latent_dim, h, w)
        return self.decoder(z)  # (B, 3, H, W) in about [0, 1]

    def reconstruction_loss(self, frames: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
        """Mean squared error of the reconstruction; with ``weights`` ``(B, h, w)`` at ``input_hw``, each
        pixel's error weighted (normalized by the mean weight)."""
        return self.losses(frames, weights)[0]

    def losses(
        self,
        frames: torch.Tensor,
        weights: torch.Tensor | None = None,
        states: torch.Tensor | None = None,
        metric_loss: str = "linear",
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """:meth:`reconstruction_loss`, and with ``states`` ``(B, K)`` the distance-matching loss: how far
        the latent distances between the frames of the batch are from their states' distances, 0 when
        latent L2 is proportional to state distance over every pair (so a planner's latent cost follows
        the task objects). The batch is encoded once for both.

        ``metric_loss``: ``linear`` compares the distances each scaled to a mean of 1 (far pairs dominate);
        ``log`` compares their logarithms up to one shared offset (the variance of the log ratio), so a
        2 cm pair counts as much as a 40 cm one; ``rank`` adds to ``linear`` the
        :func:`triplet_ranking_loss`, the order of two frames' distances to a third, as a planner
        ranks candidates against a goal."""
        if metric_loss not in METRIC_LOSSES:
            raise VtwmError(f"Unknown metric_loss {metric_loss!r}. Valid: {', '.join(METRIC_LOSSES)}")
        x = self._prepare(frames)
        tokens = self.encode(frames)  # (B, S, D)
        err = (self._reconstruct(tokens) - x) ** 2  # (B, 3, h, w)
        if weights is None:
            recon = err.mean()
        else:
            w = weights[:, None]
            recon = (err * w).mean() / w.mean()
        if states is None:
            return recon, None
        d_lat = torch.pdist(tokens.flatten(1))  # (B (B - 1) / 2,)
        d_state = torch.pdist(states.float())
        if metric_loss != "log":
            linear = ((d_lat / d_lat.mean().clamp_min(1e-8) - d_state / d_state.mean().clamp_min(1e-8)) ** 2).mean()
            if metric_loss == "linear":
                return recon, linear
            return recon, linear + triplet_ranking_loss(tokens.flatten(1), states.float())
        keep = d_state > LOG_MIN_DISTANCE  # pairs of (nearly) the same state have no log distance
        if not bool(keep.any()):
            return recon, torch.zeros((), device=tokens.device)
        ratio = torch.log(d_lat[keep].clamp_min(1e-6)) - torch.log(d_state[keep])  # (pairs,)
        return recon, ((ratio - ratio.mean()) ** 2).mean()

    def save(self, path: Path) -> None:
        torch.save({"config": asdict(self.config), "name": self.name, "state": self.state_dict()}, path)

    @classmethod
    def load(cls, path: Path) -> ConvAutoencoder:
        if not Path(path).exists():
            raise WeightsNotFound(f"No autoencoder weights at {path}; train them with `vtdata train-encoder`")
        ckpt = load_weights(Path(path), "autoencoder weights file")
        require_keys(ckpt, ("config", "name", "state"), Path(path), "autoencoder weights file")
        try:
            model = cls(ConvAEConfig(**ckpt["config"]), str(ckpt["name"]))
            model.load_state_dict(ckpt["state"])
        except (TypeError, RuntimeError, VtwmError) as exc:
            raise InvalidWeights(
                f"{path} is not a valid autoencoder weights file: {str(exc).splitlines()[0][:300]}"
            ) from None
        return model.eval()


def triplet_ranking_loss(latents: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
    """Which of two frames is nearer a third, as a planner ranks candidates against a goal: over every
    triplet (anchor a, frames i, j) of the batch whose state distances to a differ by more than
    ``RANK_MIN_GAP``, the logistic loss of ordering the latent distances the same way (scaled by the
    mean latent distance, so only the order counts). ``latents`` ``(B, F)``, ``states`` ``(B, K)``."""
    d_lat = torch.cdist(latents, latents)  # (B, B)
    d_state = torch.cdist(states, states)
    gap_lat = d_lat[:, :, None] - d_lat[:, None, :]  # (B, B, B): d(a, i) - d(a, j)
    gap_state = d_state[:, :, None] - d_state[:, None, :]
    keep = gap_state.abs() > RANK_MIN_GAP
    if not bool(keep.any()):
        return torch.zeros((), device=latents.device)
    scale = RANK_TEMPERATURE * d_lat.sum() / max(len(latents) * (len(latents) - 1), 1)
    return F.softplus(-torch.sign(gap_state[keep]) * gap_lat[keep] / scale.clamp_min(1e-8)).mean()


def train_autoencoder(
    model: ConvAutoencoder,
    frames: np.ndarray,
    steps: int,
    batch_size: int = 32,
    lr: float = 2e-3,
    seed: int = 0,
    weights: np.ndarray | None = None,
    states: np.ndarray | None = None,
    metric_weight: float = 1.0,
    metric_loss: str = "linear",
    groups: np.ndarray | None = None,
    neighbours: int = 0,
) -> list[float]:
    """Fit ``model`` to ``frames`` ``(N, H, W, 3)`` uint8, optionally with per-pixel loss ``weights``
    ``(N, h, w)`` at the model's input size, and with ``states`` ``(N, K)`` the
    distance-matching loss of :meth:`losses` (``metric_loss``) added with ``metric_weight``; returns the loss per step (tqdm progress).

    ``groups`` ``(N,)`` (ints: the task of each frame) draws each batch from one group, chosen in
    proportion to its size, so the distance-matching loss only compares states of one task (whose
    vectors may mean different things, zero-padded to one width).

    ``neighbours`` > 0 (with ``states``) builds each batch of ``batch_size // (neighbours + 1)`` random
    frames, each with ``neighbours`` frames drawn from its ``NEIGHBOUR_POOL`` nearest states (in its group).
    Random batches hold almost only far pairs (tens of cm apart), so the distance-matching loss barely
    sees the few-cm differences a planner's last CEM iterations choose between; these batches do."""
    if len(frames) == 0:
        raise VtwmError("no frames to train the autoencoder on")
    if neighbours < 0 or (neighbours and states is None):
        raise VtwmError(f"neighbours must be >= 0, and > 0 only with states; got {neighbours}")
    if neighbours and batch_size < neighbours + 1:
        raise VtwmError(f"batch_size {batch_size} cannot hold a frame and its {neighbours} neighbours")
    if groups is not None and len(groups) != len(frames):
        raise VtwmError(f"{len(groups)} groups for {len(frames)} frames")
    g = torch.Generator().manual_seed(seed)
    data = torch.from_numpy(np.ascontiguousarray(frames))
    weight_map = torch.from_numpy(np.ascontiguousarray(weights)) if weights is not None else None  # any float dtype
    state_vec = torch.from_numpy(np.ascontiguousarray(states, dtype=np.float32)) if states is not None else None
    if state_vec is not None and len(state_vec) != len(data):
        raise VtwmError(f"{len(state_vec)} states for {len(data)} frames")
    members = [torch.from_numpy(np.flatnonzero(groups == k)) for k in np.unique(groups)] if groups is not None else []
    share = torch.tensor([len(m) for m in members], dtype=torch.float64)
    everything = torch.arange(len(data))
    near = nearest_states(state_vec, members or [everything]) if neighbours and state_vec is not None else None
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=0.0)
    model.train()
    history = []
    for step in tqdm(range(steps), desc=f"train-encoder {model.name}", leave=False):
        pool = members[int(torch.multinomial(share, 1, generator=g))] if members else everything
        if near is not None:
            anchors = pool[torch.randint(len(pool), (batch_size // (neighbours + 1),), generator=g)]  # (A,)
            pick = torch.rand((len(anchors), near.shape[1]), generator=g).argsort(dim=1)[:, :neighbours]
            idx = torch.cat([anchors, near[anchors].gather(1, pick).flatten()])  # (A (1 + neighbours),)
        else:
            idx = pool[torch.randint(len(pool), (min(batch_size, len(pool)),), generator=g)]
        for group in opt.param_groups:  # cosine decay to 5 %
            group["lr"] = lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * step / steps)))
        batch_states = state_vec[idx] if state_vec is not None and len(idx) > 2 else None
        loss, metric = model.losses(
            data[idx], weight_map[idx].float() if weight_map is not None else None, batch_states, metric_loss
        )
        if metric is not None:
            loss = loss + metric_weight * metric
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        history.append(float(loss.detach()))
    model.eval()
    return history


def nearest_states(states: torch.Tensor, members: list[torch.Tensor], pool: int = NEIGHBOUR_POOL) -> torch.Tensor:
    """``(N, pool)``: each frame's nearest other states (L2), indices into ``states`` ``(N, K)``, searched
    within its group (``members``: the indices of each group); a group of fewer frames repeats its own."""
    out = torch.zeros((len(states), pool), dtype=torch.long)
    for idx in members:
        x = states[idx]  # (n, K)
        k = min(pool, len(idx) - 1)
        for i in range(0, len(idx), 1024):
            d = torch.cdist(x[i : i + 1024], x, compute_mode="donot_use_mm_for_euclid_dist")  # (b, n), exact
            d[torch.arange(len(d)), torch.arange(i, i + len(d))] = float("inf")  # not itself
            order = d.topk(max(k, 1), largest=False).indices  # a group of one: itself, its only column
            out[idx[i : i + len(d)]] = idx[order[:, torch.arange(pool) % order.shape[1]]]
    return out
