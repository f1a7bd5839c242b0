"""The visuo-tactile world model's predictor: factorized space-time attention over vision and touch
tokens, cross-attending to action tokens (after VT-WM).

Shapes: B batch, T timesteps (6 Hz), Sv vision tokens and St tactile tokens per step (all four
sensors), A action tokens per step (the 30 Hz actions of one 6 Hz step), W model width.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import torch
from torch import nn

from vtwm.attention import MLP, Attention, Cache, SpaceTime, sinusoidal
from vtwm.errors import VtwmError


class ConfigError(VtwmError, ValueError):
    """An invalid world-model setting; the message names the setting and what would be valid."""


def check_token_norm(names: Sequence[str], use_tactile: bool = True, label: str = "token_norm") -> tuple[str, ...]:
    """``names`` (``WMConfig.token_norm``) as a tuple, once each of the streams a model has (vision, and
    tactile with ``use_tactile``); otherwise a ConfigError naming them, after ``label``."""
    streams = ("vision", "tactile") if use_tactile else ("vision",)
    names = tuple(names)
    if any(n not in streams for n in names) or len(set(names)) < len(names):
        raise ConfigError(f"{label} {' '.join(names)}: each of {', '.join(streams)} at most once")
    return names


@dataclass
class WMConfig:
    """Predictor settings.

    Attributes:
        vision_tokens: Vision latent tokens per frame (Sv).
        vision_dim: Channels of a vision latent token.
        tactile_tokens: Tactile latent tokens per frame, all sensors together (St); 0 with ``use_tactile`` off.
        tactile_dim: Channels of a tactile latent token.
        action_dim: Size of one action (8: wrist delta position, quaternion, hand).
        action_chunk: Actions per 6 Hz step (A; 5 at 30 Hz).
        width: Model width (W).
        depth: Number of blocks.
        heads: Attention heads.
        mlp_ratio: Hidden size of the MLPs relative to ``width``.
        context: Longest context in frames (9 frames = 1.5 s at 6 Hz).
        use_tactile: False gives the vision-only baseline (no tactile inputs or heads).
        dropout: Dropout probability in attention and MLPs.
        predict_delta: The heads predict the change from the current latents (zero-initialized, so an
            untrained model copies the last frame) instead of the next latents themselves.
        token_norm: The streams ("vision", "tactile") standardized per token: each token's own mean over
            the training frames removed (a fingertip at rest, the empty scene) and scaled by its channel's
            spread about those means, so what changes weighs in the input and not the fixed pattern
            around it. The others, per channel over tokens and frames (the default).
    """

    vision_tokens: int = 16
    vision_dim: int = 16
    tactile_tokens: int = 16
    tactile_dim: int = 16
    action_dim: int = 8
    action_chunk: int = 5
    width: int = 64
    depth: int = 2
    heads: int = 4
    mlp_ratio: float = 4.0
    context: int = 9
    use_tactile: bool = True
    dropout: float = 0.0
    predict_delta: bool = True
    token_norm: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.token_norm = check_token_norm(self.token_norm, self.use_tactile)  # (a list, from a checkpoint's JSON)
        for name in ("vision_tokens", "vision_dim", "action_dim", "action_chunk", "width", "depth", "heads", "context"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.use_tactile and (self.tactile_tokens < 1 or self.tactile_dim < 1):
            raise ConfigError("with use_tactile, tactile_tokens and tactile_dim must be >= 1")
        if self.width % self.heads or (self.width // self.heads) % 2:
            raise ConfigError(f"width ({self.width}) must split into heads ({self.heads}) of even size (for RoPE)")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout must be in [0, 1), got {self.dropout}")

    @property
    def state_tokens(self) -> int:
        """Tokens per timestep in the vision-touch stream."""
        return self.vision_tokens + (self.tactile_tokens if self.use_tactile else 0)


PRESETS: dict[str, dict[str, object]] = {
    # trains in minutes on 2 CPU cores
    "tiny": {"width": 32, "depth": 2, "heads": 2},
    # sized like the paper's predictor (12 layers, about 95M trained parameters); its vision and
    # tactile latents come from Cosmos CI16x16 (16 channels, 16x16 tokens at 256 px) and Sparsh
    "paper": {
        "vision_tokens": 256,
        "vision_dim": 16,
        "tactile_tokens": 4 * 49,
        "tactile_dim": 768,
        "width": 464,
        "depth": 12,
        "heads": 8,
    },
}


def preset(name: str, **overrides: object) -> WMConfig:
    """A named preset, with fields overridden; unknown names raise with the list of presets."""
    if name not in PRESETS:
        raise ConfigError(f"Unknown preset {name!r}. Available presets: {', '.join(sorted(PRESETS))}")
    values = {**PRESETS[name], **overrides}
    unknown = sorted(set(values) - set(asdict(WMConfig())))
    if unknown:
        raise ConfigError(f"Unknown WMConfig key(s) {unknown}. Valid keys: {', '.join(sorted(asdict(WMConfig())))}")
    return WMConfig(**values)  # type: ignore[arg-type]


class Block(nn.Module):
    """One layer: space-time attention in both streams, state tokens cross-attend to the step's actions, MLPs."""

    def __init__(self, cfg: WMConfig) -> None:
        super().__init__()
        self.state_st = SpaceTime(cfg.width, cfg.heads, cfg.dropout)
        self.action_st = SpaceTime(cfg.width, cfg.heads, cfg.dropout)
        self.norm_x, self.norm_a = nn.LayerNorm(cfg.width), nn.LayerNorm(cfg.width)
        self.cross = Attention(cfg.width, cfg.heads, cfg.dropout)
        self.norm_m, self.norm_ma = nn.LayerNorm(cfg.width), nn.LayerNorm(cfg.width)
        self.mlp, self.mlp_a = MLP(cfg.width, cfg.mlp_ratio, cfg.dropout), MLP(cfg.width, cfg.mlp_ratio, cfg.dropout)

    def forward(self, x: torch.Tensor, a: torch.Tensor, window: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        # x: (B, T, S, W) vision-touch tokens; a: (B, T, A, W) action tokens
        a = self.act(a, window)
        return self.fuse(self.state_st(x, window), a), a

    def act(self, a: torch.Tensor, window: int | None = None) -> torch.Tensor:
        """The action stream's layer (it never reads the vision-touch tokens)."""
        a = self.action_st(a, window)
        return a + self.mlp_a(self.norm_ma(a))

    def fuse(
        self,
        x: torch.Tensor,
        a: torch.Tensor | tuple[torch.Tensor, torch.Tensor],
        query_weights: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Cross-attention of the (attended) vision-touch tokens to their step's action tokens (or to
        their keys and values from :meth:`action_memory`), then the MLP. ``query_weights``: the
        cross-attention's queries-only :meth:`Attention.position_weights` (inference)."""
        b, t, s, w = x.shape
        q = self.norm_x(x).reshape(b * t, s, w)
        memory = a if isinstance(a, tuple) else self.action_memory(a)  # each step sees its own actions only
        attended = (
            self.cross(q, memory=memory) if query_weights is None else self.cross.folded(q, query_weights, memory)
        )
        x = x + attended.view(b, t, s, w)
        return x + self.mlp(self.norm_m(x))

    def action_memory(self, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The cross-attention's keys and values of action tokens ``a (B, T, A, W)``: ``(B*T, H, A, Dh)``."""
        b, t, n, w = a.shape
        return self.cross.keys_values(self.norm_a(a).reshape(b * t, n, w))

    def step_weights(self, steps: int, tokens: int) -> tuple:
        """Position-folded weights :meth:`step` reuses at every step (see :meth:`SpaceTime.step_weights`)."""
        return self.state_st.step_weights(steps, tokens), self.cross.position_weights(tokens, queries_only=True)

    def step(
        self,
        x: torch.Tensor,
        memory: tuple[torch.Tensor, torch.Tensor],
        cache: Cache,
        offset: int,
        keep: int,
        weights: tuple | None = None,
    ) -> tuple[torch.Tensor, Cache]:
        """The vision-touch stream for one new timestep ``x (B, 1, S, W)`` at ``offset``, given the
        keys and values of this layer's action tokens for it (:meth:`action_memory`) and the cached
        earlier timesteps (``weights``: :meth:`step_weights` covering ``offset``)."""
        state, cross = weights if weights is not None else self.step_weights(offset + 1, x.shape[2])
        x, cache = self.state_st.step(x, cache, offset, keep, state)
        return self.fuse(x, memory, cross), cache


def _horizon(context: int, actions: int) -> int:
    """Steps imagined from ``context`` frames under ``actions`` action chunks (the context's transitions first)."""
    if actions - (context - 1) < 1:
        raise ConfigError(f"actions must cover the {context - 1} context transitions and >= 1 step, got {actions}")
    return actions - (context - 1)


class WorldModel(nn.Module):
    """Predicts the next vision and touch latents from the past ones and the actions taken.

    ``forward`` output at step k is the prediction for step k+1, having seen steps <= k only.
    """

    def __init__(self, cfg: WMConfig) -> None:
        super().__init__()
        self.config = cfg
        w = cfg.width
        self.vision_in = nn.Linear(cfg.vision_dim, w)
        self.register_buffer("vision_pos", sinusoidal(cfg.vision_tokens, w), persistent=False)
        self.action_in = nn.Linear(cfg.action_dim, w)
        self.register_buffer("action_pos", sinusoidal(cfg.action_chunk, w), persistent=False)
        self.modality = nn.Parameter(torch.zeros(3, w))  # vision, touch, action
        if cfg.use_tactile:
            self.tactile_in = nn.Linear(cfg.tactile_dim, w)
            self.register_buffer("tactile_pos", sinusoidal(cfg.tactile_tokens, w), persistent=False)
            self.tactile_out = nn.Linear(w, cfg.tactile_dim)
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.depth))
        self._block_list: list[Block] = [b for b in self.blocks if isinstance(b, Block)]  # typed view, same modules
        self.norm = nn.LayerNorm(w)
        self.vision_out = nn.Linear(w, cfg.vision_dim)
        # inputs are standardized per channel (statistics of the training data, see set_normalization),
        # so actions of a few millimetres weigh as much as latents of a few units
        tokens = {"vision": cfg.vision_tokens, "tactile": cfg.tactile_tokens}
        for name, size in (("action", cfg.action_dim), ("vision", cfg.vision_dim), ("tactile", cfg.tactile_dim)):
            shape = (tokens[name], size) if name in cfg.token_norm else (size,)  # (S, D) per token, (D,) per channel
            self.register_buffer(f"{name}_shift", torch.zeros(shape))
            self.register_buffer(f"{name}_scale", torch.ones(shape))
        self.apply(self._init)
        if cfg.predict_delta:  # an untrained model predicts no change: copy-last
            for head in (self.vision_out, getattr(self, "tactile_out", None)):
                if head is not None:
                    nn.init.zeros_(head.weight)

    @staticmethod
    def _init(module: nn.Module) -> None:
        if isinstance(module, nn.Linear):
            nn.init.normal_(module.weight, std=0.02)
            nn.init.zeros_(module.bias)

    def num_params(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def set_normalization(self, stats: dict[str, tuple[torch.Tensor, torch.Tensor]]) -> None:
        """Per-channel ``(mean, std)`` of ``action``, ``vision`` and ``tactile`` inputs (``(S, D)`` per
        token for the streams of ``token_norm``); channels that do not vary (std ~ 0, e.g. a hand
        command a task never changes) keep scale 1."""
        for name, (mean, std) in stats.items():
            want = getattr(self, f"{name}_shift").shape
            if mean.shape != want or std.shape != want:
                how = "per token" if name in self.config.token_norm else "per channel"
                raise ConfigError(
                    f"{name} statistics of shape {tuple(mean.shape)}; this model standardizes it {how}: {tuple(want)}"
                )
            scale = torch.where(std > 1e-6 * (1 + mean.abs()), std, torch.ones_like(std))
            getattr(self, f"{name}_shift").copy_(mean)
            getattr(self, f"{name}_scale").copy_(scale)

    def _norm(self, name: str, x: torch.Tensor) -> torch.Tensor:
        return (x - getattr(self, f"{name}_shift")) / getattr(self, f"{name}_scale")

    def _denorm(self, name: str, x: torch.Tensor) -> torch.Tensor:
        return x * getattr(self, f"{name}_scale") + getattr(self, f"{name}_shift")

    def forward(
        self,
        vision: torch.Tensor,
        actions: torch.Tensor,
        tactile: torch.Tensor | None = None,
        window: int | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Next-step predictions.

        Args:
            vision: ``(B, T, Sv, Dv)`` vision latents.
            actions: ``(B, T, A, action_dim)`` the actions taken after each step.
            tactile: ``(B, T, St, Dt)`` tactile latents (None for the vision-only model).
            window: Each step attends in time to the last ``window`` steps only (a sequence longer
                than the context, as the cached rollout sees it); None: all earlier steps.

        Returns:
            Predicted vision ``(B, T, Sv, Dv)`` and tactile ``(B, T, St, Dt)`` (or None) latents of steps 1..T.
        """
        cfg = self.config
        t = vision.shape[1]
        if t > cfg.context and window is None:
            raise ConfigError(f"context of {t} frames exceeds the model's {cfg.context}")
        if cfg.use_tactile != (tactile is not None):
            need = "tactile latents" if cfg.use_tactile else "no tactile latents (vision-only model)"
            raise ConfigError(f"this model takes {need}")
        x, a = self._embed_state(vision, tactile), self._embed_actions(actions)
        for block in self.blocks:
            x, a = block(x, a, window)
        return self._heads(x, vision, tactile)

    def _embed_state(self, vision: torch.Tensor, tactile: torch.Tensor | None) -> torch.Tensor:
        parts = [self.vision_in(self._norm("vision", vision)) + self.vision_pos + self.modality[0]]  # (B, T, Sv, W)
        if tactile is not None:
            parts.append(self.tactile_in(self._norm("tactile", tactile)) + self.tactile_pos + self.modality[1])
        return torch.cat(parts, dim=2)  # (B, T, S, W)

    def _embed_actions(self, actions: torch.Tensor) -> torch.Tensor:
        return self.action_in(self._norm("action", actions)) + self.action_pos + self.modality[2]  # (B, T, A, W)

    def _heads(
        self, x: torch.Tensor, vision: torch.Tensor, tactile: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Next latents from the last layer's tokens ``x`` and the current latents (for the delta)."""
        x = self.norm(x)
        sv = self.config.vision_tokens
        vision_next = self.vision_out(x[:, :, :sv])  # (B, T, Sv, Dv), standardized
        tactile_next = self.tactile_out(x[:, :, sv:]) if self.config.use_tactile else None
        if self.config.predict_delta:
            vision_next = vision_next + self._norm("vision", vision)
            if tactile_next is not None and tactile is not None:
                tactile_next = tactile_next + self._norm("tactile", tactile)
        vision_out = self._denorm("vision", vision_next)
        return vision_out, (self._denorm("tactile", tactile_next) if tactile_next is not None else None)

    @torch.no_grad()  # not inference_mode: the cached RoPE tables it creates are reused by training
    def rollout(
        self, vision: torch.Tensor, actions: torch.Tensor, tactile: torch.Tensor | None = None, cached: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Imagine ``H`` steps ahead for ``K`` candidate action sequences at once.

        Exact by default: every step reruns the model over the last ``context`` frames. ``cached``
        computes each step's new frame only, over cached keys and values (see :meth:`step`): the
        same predictions while context and rollout fit in ``context`` frames, several times faster,
        and a sliding-window approximation beyond.

        Args:
            vision: ``(C, Sv, Dv)`` context latents (C >= 1 frames, shared by all candidates).
            actions: ``(K, C - 1 + H, A, action_dim)``: the actions between the context frames, then the
                H candidate actions.
            tactile: ``(C, St, Dt)`` context tactile latents (None for the vision-only model).

        Returns:
            Imagined vision ``(K, H, Sv, Dv)`` and tactile ``(K, H, St, Dt)`` (or None) latents.
        """
        k = actions.shape[0]
        horizon = _horizon(vision.shape[0], actions.shape[1])
        vis = vision[None].expand(k, -1, -1, -1)  # (K, C, Sv, Dv)
        tac = tactile[None].expand(k, -1, -1, -1) if tactile is not None else None
        if cached:
            return self._cached_rollout(vis, actions, tac, horizon)
        out_v, out_t = [], []
        window = self.config.context
        for _ in range(horizon):
            n = vis.shape[1]
            lo = max(0, n - window)
            pv, pt = self(vis[:, lo:], actions[:, lo:n], tac[:, lo:] if tac is not None else None)
            nv = pv[:, -1:]  # (K, 1, Sv, Dv)
            vis = torch.cat([vis, nv], dim=1)
            out_v.append(nv)
            if tac is not None and pt is not None:
                nt = pt[:, -1:]
                tac = torch.cat([tac, nt], dim=1)
                out_t.append(nt)
        return torch.cat(out_v, dim=1), (torch.cat(out_t, dim=1) if out_t else None)

    def imagine(
        self, vision: torch.Tensor, actions: torch.Tensor, tactile: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """:meth:`rollout`'s cached rollout (what a planner imagines) of a batch of contexts, with gradients:
        vision ``(K, C, Sv, Dv)``, actions ``(K, C - 1 + H, A, action_dim)``, tactile ``(K, C, St, Dt)`` ->
        imagined ``(K, H, Sv, Dv)`` and ``(K, H, St, Dt)`` (or None)."""
        return self._cached_rollout(vision, actions, tactile, _horizon(vision.shape[1], actions.shape[1]))

    def _cached_rollout(
        self, vis: torch.Tensor, actions: torch.Tensor, tac: torch.Tensor | None, horizon: int
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Each new frame once, over a sliding cache of the last ``context`` frames' keys and values;
        the action stream (independent of the frames) in one pass with the same sliding window."""
        window, c = self.config.context, vis.shape[1]
        a = self._embed_actions(actions)  # (K, C-1+H, A, W)
        per_layer = []
        k_total = a.shape[0]
        for block in self._block_list:
            a = block.act(a, window)
            keys, values = block.action_memory(a)  # (K*T, H, A, Dh): every step's, in one call
            per_layer.append((keys.unflatten(0, (k_total, -1)), values.unflatten(0, (k_total, -1))))
        caches: list[Cache] = [None] * len(self.blocks)
        steps = c - 1 + horizon
        weights = [block.step_weights(steps, self.config.state_tokens) for block in self._block_list]
        out_v, out_t = [], []
        v, t = vis[:, :1], tac[:, :1] if tac is not None else None
        for n in range(steps):
            x = self._embed_state(v, t)  # (K, 1, S, W)
            for i, block in enumerate(self._block_list):
                memory = (per_layer[i][0][:, n], per_layer[i][1][:, n])  # (K, H, A, Dh)
                x, caches[i] = block.step(x, memory, caches[i], n, window, weights[i])
            pv, pt = self._heads(x, v, t)
            if n + 1 < c:  # still in the context: the next input is the true frame
                v, t = vis[:, n + 1 : n + 2], tac[:, n + 1 : n + 2] if tac is not None else None
                continue
            out_v.append(pv)
            v, t = pv, pt
            if pt is not None:
                out_t.append(pt)
        return torch.cat(out_v, dim=1), (torch.cat(out_t, dim=1) if out_t else None)
