"""Attention building blocks of the world model: sinusoidal and rotary position embeddings, multi-head
attention with RoPE (and a one-step form over a key/value ring buffer), MLPs, factorized space-time
self-attention.
"""

from __future__ import annotations

import functools
import math

import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812


def sinusoidal(n: int, dim: int) -> torch.Tensor:
    """Fixed sinusoidal embeddings ``(n, dim)`` of positions 0..n-1."""
    pos = torch.arange(n, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    emb = torch.zeros(n, dim)
    emb[:, 0::2] = torch.sin(pos * freq)
    emb[:, 1::2] = torch.cos(pos * freq[: dim // 2])
    return emb


@functools.lru_cache(maxsize=64)
def _rope_table(length: int, dim: int, device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """cos and sin ``(L, Dh)`` of positions 0..L-1, each frequency repeated for both halves."""
    half = dim // 2
    freq = 1.0 / (10000.0 ** (torch.arange(half, dtype=torch.float32) / half))
    angle = torch.arange(length, dtype=torch.float32)[:, None] * freq[None]  # (L, Dh/2)
    angle = torch.cat([angle, angle], dim=-1)  # (L, Dh)
    return angle.cos().to(device, dtype), angle.sin().to(device, dtype)


def rope(x: torch.Tensor, offset: int = 0, heads_last: bool = False) -> torch.Tensor:
    """Rotary position embedding of ``x`` (..., L, Dh) at positions offset..offset+L-1 (or of
    ``x (..., L, H, Dh)`` with ``heads_last``, the layout a linear layer's output has): each pair
    (x_i, x_{i+Dh/2}) rotated by its position times its frequency."""
    length = x.shape[-3] if heads_last else x.shape[-2]
    cos, sin = _rope_table(offset + length, x.shape[-1], x.device, x.dtype)
    cos, sin = cos[offset:], sin[offset:]
    if heads_last:
        cos, sin = cos[:, None], sin[:, None]  # (L, 1, Dh)
    x1, x2 = x.chunk(2, dim=-1)
    return x * cos + torch.cat([-x2, x1], dim=-1) * sin


Cache = tuple[torch.Tensor, torch.Tensor] | None  # one temporal attention's keys and values (L, N, H, Dh)


class Attention(nn.Module):
    """Multi-head attention with RoPE on queries and keys (self- or cross-attention)."""

    def __init__(self, width: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.kv = nn.Linear(width, 2 * width)
        self.out = nn.Linear(width, width)
        self.dropout = dropout

    def forward(
        self,
        x: torch.Tensor,
        context: torch.Tensor | None = None,
        causal: bool = False,
        mask: torch.Tensor | None = None,
        memory: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        # x: (N, L, W); context: (N, M, W) (itself when None); mask: (L, M) bool, True = may attend;
        # memory: the context's keys and values from :meth:`keys_values`, instead of ``context``
        n, length, width = x.shape
        # RoPE on the contiguous (N, L, H, Dh) layout, then heads first for attention
        q = rope(self.q(x).view(n, length, self.heads, -1), heads_last=True).transpose(1, 2)  # (N, H, L, Dh)
        k, v = memory if memory is not None else self.keys_values(x if context is None else context)
        drop = self.dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=drop, is_causal=causal and mask is None)
        return self.out(y.transpose(1, 2).reshape(n, length, width))

    def keys_values(self, ctx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Keys (with RoPE) and values ``(N, H, M, Dh)`` of ``ctx (N, M, W)``."""
        k, v = self.kv(ctx).view(*ctx.shape[:2], 2, self.heads, -1).unbind(2)  # (N, M, H, Dh) each
        return rope(k, heads_last=True).transpose(1, 2), v.transpose(1, 2)

    def step_projections(self, positions: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Weights and biases ``(positions, 3W, W)``, ``(positions, 3W)`` of the query/key/value projection
        at each position, with RoPE (a fixed rotation per position) and the 1/sqrt(Dh) score scale folded
        in: what :meth:`step` applies in one matmul."""
        width = self.q.in_features
        dh = width // self.heads
        eye = torch.eye(dh, device=self.q.weight.device, dtype=self.q.weight.dtype)
        # row i of rot[p]: basis vector i rotated at position p, so that rope(x) at p == x @ rot[p]
        rot = rope(eye[:, None].expand(dh, positions, dh)).transpose(0, 1)  # (P, Dh, Dh)
        block = torch.block_diag(*[torch.ones(dh, dh)] * self.heads).to(eye)  # (W, W) pattern of the heads
        rot_w = rot.repeat(1, self.heads, self.heads) * block  # (P, W, W) block-diagonal
        wq, bq = self.q.weight * dh**-0.5, self.q.bias * dh**-0.5  # (W, W), (W,)
        wk, wv = self.kv.weight[:width], self.kv.weight[width:]
        bk, bv = self.kv.bias[:width], self.kv.bias[width:]
        # y = x W^T + b, then y @ R  ==  x (R^T W)^T + b R
        weight = torch.cat([rot_w.transpose(1, 2) @ wq, rot_w.transpose(1, 2) @ wk, wv.expand(positions, -1, -1)], 1)
        bias = torch.cat([bq @ rot_w, bk @ rot_w, bv.expand(positions, -1)], dim=1)
        return weight, bias

    def step(
        self,
        x: torch.Tensor,
        cache: tuple[torch.Tensor, torch.Tensor] | None,
        offset: int,
        keep: int,
        projections: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Causal self-attention of one new position ``x (N, 1, W)`` at ``offset`` over the cached keys and
        values of earlier positions (RoPE scores depend on offsets only); keeps the last ``keep``.

        The cache is a ring buffer ``(keep, N, H, Dh)`` of keys and values, position-major so that each
        write is one contiguous slice and the scores of the single query are a broadcast product (at
        these sizes, cheaper than batched matmuls of one row). ``projections`` are
        :meth:`step_projections` covering ``offset`` (computed here when None).
        """
        n, _, width = x.shape
        if projections is None or projections[0].shape[0] <= offset:
            projections = self.step_projections(offset + 1)
        qkv = F.linear(x[:, 0], projections[0][offset], projections[1][offset])  # (N, 3W), RoPE'd and scaled
        q, k, v = qkv.view(n, 3, self.heads, -1).unbind(1)  # (N, H, Dh) each
        if cache is None:  # attention does not care about key order
            cache = (k.new_zeros(keep, *k.shape), v.new_zeros(keep, *v.shape))
        slot = offset % keep
        if torch.is_grad_enabled() and (k.requires_grad or cache[0].requires_grad):  # training through a rollout
            index = torch.tensor([slot], device=k.device)
            cache = (cache[0].index_copy(0, index, k[None]), cache[1].index_copy(0, index, v[None]))
        else:  # in place: inference
            cache[0][slot], cache[1][slot] = k, v
        valid = min(offset + 1, keep)
        scores = (cache[0][:valid] * q).sum(-1)  # (L, N, H)
        weights = torch.softmax(scores, dim=0)
        y = (weights[..., None] * cache[1][:valid]).sum(0)  # (N, H, Dh)
        return self.out(y.reshape(n, 1, width)), cache

    def position_weights(self, positions: int, queries_only: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`step_projections` laid out for :meth:`folded`: weights ``(L, W, 3W)`` (or ``(L, W, W)``,
        queries only, for cross-attention to given keys and values) and biases ``(L, 3W)`` / ``(L, W)``."""
        weight, bias = self.step_projections(positions)
        if queries_only:
            width = self.q.in_features
            weight, bias = weight[:, :width], bias[:, :width]
        return weight.transpose(1, 2).contiguous(), bias.contiguous()

    def folded(
        self,
        x: torch.Tensor,
        weights: tuple[torch.Tensor, torch.Tensor],
        memory: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """:meth:`forward` without a mask (self-attention, or cross-attention to ``memory``) through
        :meth:`position_weights` of ``x``'s positions: one batched matmul over positions gives every
        position's RoPE'd, scaled queries (and keys and values) at once. For inference."""
        n, length, width = x.shape
        weight, bias = weights
        y = torch.baddbmm(bias[:, None], x.transpose(0, 1), weight)  # (L, N, 3W) or (L, N, W)
        if memory is None:
            q, k, v = y.view(length, n, 3, self.heads, -1).permute(2, 1, 3, 0, 4).unbind(0)  # (N, H, L, Dh)
        else:
            q, (k, v) = y.view(length, n, self.heads, -1).permute(1, 2, 0, 3), memory
        y = F.scaled_dot_product_attention(q, k, v, scale=1.0)  # the scale is in the queries
        return self.out(y.transpose(1, 2).reshape(n, length, width))


class MLP(nn.Module):
    def __init__(self, width: int, ratio: float, dropout: float) -> None:
        super().__init__()
        hidden = int(width * ratio)
        self.net = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, width), nn.Dropout(dropout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class SpaceTime(nn.Module):
    """Factorized self-attention: over the tokens of one timestep, then (causally) over time per token."""

    def __init__(self, width: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.norm_s, self.norm_t = nn.LayerNorm(width), nn.LayerNorm(width)
        self.spatial = Attention(width, heads, dropout)
        self.temporal = Attention(width, heads, dropout)

    def forward(self, x: torch.Tensor, window: int | None = None) -> torch.Tensor:
        """Causal in time; with ``window``, each step sees only the last ``window`` steps (itself included),
        which is what the sliding cache of :meth:`step` computes."""
        b, t, s, w = x.shape  # (B, T, S, W)
        x = x + self.spatial(self.norm_s(x).reshape(b * t, s, w)).view(b, t, s, w)
        xt = self.norm_t(x).transpose(1, 2).reshape(b * s, t, w)  # (B*S, T, W)
        mask = None
        if window is not None and window < t:
            lag = torch.arange(t, device=x.device)[:, None] - torch.arange(t, device=x.device)[None]
            mask = (lag >= 0) & (lag < window)  # (T, T)
        return x + self.temporal(xt, causal=True, mask=mask).view(b, s, t, w).transpose(1, 2)

    def step_weights(self, steps: int, tokens: int) -> tuple[tuple[torch.Tensor, torch.Tensor], ...]:
        """What :meth:`step` reuses at every step: the spatial attention's :meth:`Attention.position_weights`
        for ``tokens`` and the temporal one's :meth:`Attention.step_projections` for ``steps``."""
        return self.spatial.position_weights(tokens), self.temporal.step_projections(steps)

    def step(
        self, x: torch.Tensor, cache: Cache, offset: int, keep: int, weights: tuple | None = None
    ) -> tuple[torch.Tensor, Cache]:
        """One new timestep ``x (B, 1, S, W)``, attending in time to the cached earlier ones
        (``weights``: :meth:`step_weights` covering ``offset``; computed here when None)."""
        b, _, s, w = x.shape
        spatial, temporal = weights if weights is not None else self.step_weights(offset + 1, s)
        x = x + self.spatial.folded(self.norm_s(x).reshape(b, s, w), spatial).view(b, 1, s, w)
        y, cache = self.temporal.step(self.norm_t(x).reshape(b * s, 1, w), cache, offset, keep, temporal)
        return x + y.view(b, 1, s, w), cache
