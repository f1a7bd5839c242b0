"""The Cross-Entropy Method over action sequences, scored in the world model's imagination.

The planner searches 7-D actions ``[x, y, z, roll, pitch, yaw, hand]`` per 6 Hz step, in units of the
dataset's own motion (see :class:`ActionScale`), and maps them to the 8-D dataset action chunk
(wrist delta position, delta quaternion, hand) the model was trained on. The model enters only as a
callable, so the search is tested on known costs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from vtwm.errors import VtwmError

PLAN_DIM = 7  # x, y, z, roll, pitch, yaw, hand
HAND_INITS = ("zero", "hold", "goal")


class CEMError(VtwmError, ValueError):
    """An invalid planner setting; the message names the setting and what would be valid."""


@dataclass
class CEMConfig:
    """Planner settings (defaults as in VT-WM).

    Attributes:
        population: Candidate sequences per iteration (P).
        iterations: Refits of the sampling distribution (N).
        horizon: Planned 6 Hz steps (H; 12 = 2 s).
        elites: Best candidates the distribution is refit to.
        init_std: Initial std of every action dimension (mean 0).
        min_std: Floor of the refit std, so the search never freezes.
        bound: Actions are clipped to ``[-bound, bound]`` in plan units.
        seed: Seed of the sampling generator.
        hand_init: Initial mean of the hand entry: ``zero`` (every entry's mean is 0, the paper's way:
            hand command 0.5), ``hold`` (the hand's current closure, so a grasp is kept unless the
            search finds a better plan; see :meth:`initial_mean`) or ``goal`` (the closure the goal shows,
            not searched: the caller passes the goal's hand; a cost that does not see the hand, such as
            the privileged one, otherwise leaves it to chance whether a plan closes it).
        noise_beta: Exponent of the sampling noise's power spectrum over the horizon, ``1/f^beta``
            (iCEM's colored noise, Pinneri et al. 2020): 0, white noise, the paper's way; 2, smooth
            sequences whose steps keep a direction, so a candidate's sum over the horizon spreads wider
            (H = 12: 6.0 steps' std against white noise's 3.5), and a long rotation or reach gets sampled.
        hand_constant: The hand entry (the last) is one value per plan, its first step's held for the
            whole horizon, so a plan keeps the grasp or lets go (as demonstrations do) instead of
            flickering from step to step, which lets a rate-limited hand drift open and drop what it
            holds (False: one value per step, the paper's way).
    """

    population: int = 36
    iterations: int = 10
    horizon: int = 12
    elites: int = 5
    init_std: float = 1.0
    min_std: float = 0.05
    bound: float = 2.0
    seed: int = 0
    hand_init: str = field(default="zero", metadata={"choices": HAND_INITS})
    hand_constant: bool = False
    noise_beta: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.noise_beta <= 4:
            raise CEMError(f"noise_beta must be in [0, 4] (0 white, 2 smooth), got {self.noise_beta}")
        if self.hand_init not in HAND_INITS:
            raise CEMError(f"Unknown hand_init {self.hand_init!r}. Valid: {', '.join(HAND_INITS)}")
        for name in ("population", "iterations", "horizon", "elites"):
            if getattr(self, name) < 1:
                raise CEMError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.elites > self.population:
            raise CEMError(f"elites ({self.elites}) must be <= population ({self.population})")
        if not 0 <= self.min_std <= self.init_std or self.bound <= 0:
            raise CEMError(
                f"need 0 <= min_std <= init_std and bound > 0, got min_std {self.min_std}, "
                f"init_std {self.init_std}, bound {self.bound}"
            )

    def widened(self, factor: float) -> CEMConfig:
        """This config with the initial spread and the clip (``init_std``, ``bound``) times ``factor``
        (checked as any config is)."""
        if factor == 1.0:
            return self
        return replace(self, init_std=self.init_std * factor, bound=self.bound * factor)

    def initial_mean(self, dim: int, hand: float | None = None) -> torch.Tensor | None:
        """CEM's initial mean ``(H, dim)`` for a hand ``hand`` closed (0 open .. 1 closed; the hand now
        for ``hold``, the goal's for ``goal``): None (zeros) under ``zero``; else the hand entry is
        ``2 hand - 1`` (the plan unit whose command is that closure, see :meth:`ActionScale.to_chunks`)."""
        if self.hand_init == "zero" or hand is None:
            return None
        mean = torch.zeros(self.horizon, dim)
        mean[:, dim - 1] = float(np.clip(2.0 * hand - 1.0, -self.bound, self.bound))
        return mean


@dataclass
class CEMResult:
    """What the search found.

    Attributes:
        actions: Best sequence seen ``(H, dim)``, in plan units.
        cost: Its cost.
        history: Best cost after each iteration (non-increasing).
        mean: Final sampling mean ``(H, dim)``.
        std: Final sampling std ``(H, dim)`` (with ``mean``: where the next iteration would draw).
    """

    actions: torch.Tensor
    cost: float
    history: list[float] = field(default_factory=list)
    mean: torch.Tensor | None = None
    std: torch.Tensor | None = None


def colored_noise(beta: float, shape: tuple[int, ...], generator: torch.Generator) -> torch.Tensor:
    """Standard Gaussian noise of ``shape`` ``(..., H, D)`` whose power spectrum along ``H`` (time) falls
    as ``1/f^beta``; every entry has unit variance (``beta`` 0: ``torch.randn`` itself, white).

    Timmer and Koenig's method, as the ``colorednoise`` package (iCEM's) uses it: random Fourier
    coefficients scaled by ``f^(-beta/2)`` (the lowest frequency ``1/H`` standing in for 0), inverted,
    divided by the std that spectrum gives each step (exactly, where the package approximates it)."""
    if beta == 0:
        return torch.randn(shape, generator=generator)
    *lead, steps, dim = shape
    freqs = torch.fft.rfftfreq(steps, dtype=torch.float64).clamp_min(1.0 / steps)  # (F,)
    amp = freqs ** (-beta / 2)
    # each step's variance (times H^2): 2 a_0^2 (the mean term), 4 a_k^2 for every 0 < k < H/2, 2 a_N^2 (Nyquist)
    power = 4 * amp.square()
    power[0] /= 2
    if steps % 2 == 0:
        power[-1] /= 2
    sigma = power.sum().sqrt() / steps
    real = torch.randn((*lead, dim, len(freqs)), generator=generator, dtype=torch.float64) * amp
    imag = torch.randn((*lead, dim, len(freqs)), generator=generator, dtype=torch.float64) * amp
    imag[..., 0] = 0.0  # the mean term is real
    real[..., 0] *= math.sqrt(2)
    if steps % 2 == 0:
        imag[..., -1] = 0.0  # so is the Nyquist term
        real[..., -1] *= math.sqrt(2)
    series = torch.fft.irfft(torch.complex(real, imag), n=steps) / sigma  # (..., D, H)
    return series.transpose(-1, -2).to(torch.float32).contiguous()


def initial_distribution(
    config: CEMConfig, dim: int, init_mean: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """CEM's first sampling mean and std, each ``(H, dim)``: ``init_mean`` (None: zeros) and
    ``config.init_std`` everywhere but the hand entry under ``hand_init="goal"`` (std 0: not searched)."""
    shape = (config.horizon, dim)
    if init_mean is not None and tuple(init_mean.shape) != shape:
        raise CEMError(f"init_mean must have shape {shape}, got {tuple(init_mean.shape)}")
    mean = init_mean.clone().float() if init_mean is not None else torch.zeros(shape)
    std = torch.full(shape, config.init_std)
    if config.hand_init == "goal":
        std[:, -1] = 0.0
    return mean, std


def draw(mean: torch.Tensor, std: torch.Tensor, config: CEMConfig, generator: torch.Generator) -> torch.Tensor:
    """One iteration's ``config.population`` candidates ``(P, H, dim)`` around ``mean`` ``(H, dim)`` with
    ``std``: ``config.noise_beta``'s noise, clipped to ``config.bound``, the hand entry (the last) held
    from the first step under ``hand_constant``."""
    noise = colored_noise(config.noise_beta, (config.population, *mean.shape), generator)  # (P, H, dim)
    samples = (mean + std * noise).clamp(-config.bound, config.bound)  # (P, H, dim)
    if config.hand_constant:
        samples[..., -1] = samples[:, :1, -1]  # (P, 1) over every step
    return samples


def cem(
    cost: Callable[[torch.Tensor], torch.Tensor], dim: int, config: CEMConfig, init_mean: torch.Tensor | None = None
) -> CEMResult:
    """Minimize ``cost`` over sequences ``(H, dim)``.

    Args:
        cost: Batched cost, ``(P, H, dim)`` candidates -> ``(P,)`` (one call per iteration).
        dim: Action size per step.
        config: Search settings.
        init_mean: Initial sampling mean ``(H, dim)`` (None: zeros).
    """
    g = torch.Generator().manual_seed(config.seed)
    mean, std = initial_distribution(config, dim, init_mean)
    fixed_hand = config.hand_init == "goal"  # the hand entry stays at its initial mean
    best, best_cost, history = mean.clone(), math.inf, []
    for _ in range(config.iterations):
        samples = draw(mean, std, config, g)  # (P, H, dim)
        costs = cost(samples).detach().float().cpu()
        if costs.shape != (config.population,):
            raise CEMError(f"cost must return ({config.population},) values, got {tuple(costs.shape)}")
        costs = torch.nan_to_num(costs, nan=math.inf)
        order = torch.argsort(costs)
        elite = samples[order[: config.elites]]
        mean, std = elite.mean(0), elite.std(0, unbiased=False).clamp_min(config.min_std)
        if fixed_hand:
            std[:, -1] = 0.0
        if float(costs[order[0]]) < best_cost:
            best, best_cost = samples[order[0]].clone(), float(costs[order[0]])
        history.append(best_cost)
    return CEMResult(best, best_cost, history, mean, std)


@dataclass
class ActionScale:
    """Plan units -> dataset actions: one unit is one std of the dataset's motion per 6 Hz step.

    Attributes:
        translation: Std of the wrist translation per 6 Hz step, per axis [m] ``(3,)``.
        rotation: Std of the wrist rotation per 6 Hz step, per axis (rotation vector) [rad] ``(3,)``.
        chunk: 30 Hz actions per 6 Hz step.
        hand: The hand command the data always hold (a task that never opens or closes the hand), which
            plans then keep too; None: the plan's hand entry sets it.
    """

    translation: np.ndarray
    rotation: np.ndarray
    chunk: int = 5
    hand: float | None = None

    @classmethod
    def from_chunks(cls, chunks: np.ndarray, floor: float = 1e-3) -> ActionScale:
        """Fit to recorded action chunks ``(N, chunk, 8)``; ``floor`` keeps unused axes movable."""
        if chunks.ndim != 3 or chunks.shape[-1] != 8:
            raise CEMError(f"action chunks must be (N, chunk, 8), got {tuple(chunks.shape)}")
        step_pos = chunks[..., :3].sum(1)  # (N, 3) translation per 6 Hz step
        step_rot = quat_to_rotvec(torch.from_numpy(chunks[..., 3:7].astype(np.float32))).sum(1).numpy()
        hand = chunks[..., 7]
        return cls(
            np.maximum(step_pos.std(0), floor).astype(np.float32),
            np.maximum(step_rot.std(0), floor).astype(np.float32),
            chunks.shape[1],
            float(hand.mean()) if hand.std() < 0.01 else None,
        )

    def to_dict(self) -> dict:
        return {"translation": self.translation.tolist(), "rotation": self.rotation.tolist(), "chunk": self.chunk, "hand": self.hand}  # fmt: skip

    @classmethod
    def from_dict(cls, values: dict) -> ActionScale:
        return cls(
            np.asarray(values["translation"], np.float32),
            np.asarray(values["rotation"], np.float32),
            values["chunk"],
            values.get("hand"),
        )

    def to_chunks(self, plan: torch.Tensor) -> torch.Tensor:
        """``(..., 7)`` plan actions -> ``(..., chunk, 8)`` dataset actions: the step's motion spread evenly
        over its 30 Hz actions; hand ``0.5 + 0.5 u`` clipped to [0, 1] (u = 1 closed, -1 open), or the
        data's constant hand command."""
        if plan.shape[-1] != PLAN_DIM:
            raise CEMError(
                f"plan actions have {PLAN_DIM} entries [x, y, z, roll, pitch, yaw, hand], got {plan.shape[-1]}"
            )
        t = torch.as_tensor(self.translation, dtype=plan.dtype)
        r = torch.as_tensor(self.rotation, dtype=plan.dtype)
        dpos = plan[..., :3] * t / self.chunk
        dquat = rotvec_to_quat(plan[..., 3:6] * r / self.chunk)
        hand = (
            (0.5 + 0.5 * plan[..., 6:7]).clamp(0.0, 1.0)
            if self.hand is None
            else torch.full_like(plan[..., 6:7], self.hand)
        )
        one = torch.cat([dpos, dquat, hand], dim=-1)  # (..., 8)
        return one.unsqueeze(-2).expand(*one.shape[:-1], self.chunk, 8)


def rotvec_to_quat(v: torch.Tensor) -> torch.Tensor:
    """Rotation vectors ``(..., 3)`` [rad] -> unit quaternions ``(..., 4)`` (w, x, y, z)."""
    angle = v.norm(dim=-1, keepdim=True)
    half = angle / 2
    # sin(a/2)/a -> 1/2 as a -> 0
    scale = torch.where(angle > 1e-8, torch.sin(half) / angle.clamp_min(1e-8), torch.full_like(angle, 0.5))
    return torch.cat([torch.cos(half), v * scale], dim=-1)


def quat_to_rotvec(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternions ``(..., 4)`` (w, x, y, z) -> rotation vectors ``(..., 3)`` [rad]."""
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[..., :1] < 0, -q, q)  # the short way round
    xyz = q[..., 1:]
    s = xyz.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(s, q[..., :1])
    scale = torch.where(s > 1e-8, angle / s.clamp_min(1e-8), torch.full_like(s, 2.0))
    return xyz * scale


def latent_goal_cost(
    rollout: Callable[[torch.Tensor], torch.Tensor], goal: torch.Tensor, scale: ActionScale
) -> Callable[[torch.Tensor], torch.Tensor]:
    """The VT-WM cost: L2 distance between the last imagined vision latent and the goal's.

    Args:
        rollout: Dataset action chunks ``(P, H, chunk, 8)`` -> imagined vision latents ``(P, H, Sv, Dv)``.
        goal: Goal vision latents ``(Sv, Dv)``.
        scale: Plan units -> dataset actions.
    """

    def cost(plan: torch.Tensor) -> torch.Tensor:
        final = rollout(scale.to_chunks(plan))[:, -1]  # (P, Sv, Dv)
        return (final - goal).flatten(1).norm(dim=1)

    return cost


def touch_balance(goal: torch.Tensor, goal_touch: torch.Tensor, weight: float = 1.0) -> float:
    """The touch term's factor in :func:`latent_touch_goal_cost`: ``weight * sqrt(Sv * Dv / (St * Dt))``,
    so that with ``weight`` 1 an equal per-element error weighs the same in the vision ``goal`` and the
    tactile ``goal_touch`` latents."""
    if not weight > 0:
        raise CEMError(f"the touch weight must be > 0, got {weight}")
    return weight * (goal.numel() / goal_touch.numel()) ** 0.5


def latent_touch_goal_cost(
    rollout: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor | None]],
    goal: torch.Tensor,
    goal_touch: torch.Tensor,
    scale: ActionScale,
    weight: float = 1.0,
) -> Callable[[torch.Tensor], torch.Tensor]:
    """The latent cost plus the same distance between the last imagined tactile latents and the goal's.

    The touch term is scaled by ``sqrt(Sv * Dv / (St * Dt))``, so that with ``weight`` 1 an equal
    per-element error weighs the same in both streams: a grasp the goal shows (fingertips in contact)
    costs what a scene error of the same size costs, where the scene barely shows it.

    Args:
        rollout: Dataset action chunks ``(P, H, chunk, 8)`` -> imagined vision ``(P, H, Sv, Dv)`` and
            tactile ``(P, H, St, Dt)`` latents (as ``WorldModel.rollout`` gives them; a rollout without
            touch, None, is refused when the cost is called).
        goal: Goal vision latents ``(Sv, Dv)``.
        goal_touch: Goal tactile latents ``(St, Dt)``.
        scale: Plan units -> dataset actions.
        weight: Weight of the touch term (> 0).
    """
    balance = touch_balance(goal, goal_touch, weight)

    def cost(plan: torch.Tensor) -> torch.Tensor:
        vision, touch = rollout(scale.to_chunks(plan))
        if touch is None:
            raise CEMError("the rollout imagines no touch (a vision-only model): use the latent cost")
        seen = (vision[:, -1] - goal).flatten(1).norm(dim=1)  # (P,)
        felt = (touch[:, -1] - goal_touch).flatten(1).norm(dim=1)  # (P,)
        return seen + balance * felt

    return cost
