"""Training the world model: teacher forcing plus sampling loss, warmup + cosine schedule, exact resume.

Data are latent episodes at 6 Hz (see :class:`vtwm.data.LatentEpisodes`); batches are windows of ``context``
frames, used whole for teacher forcing and, from their first ``context - horizon`` frames, for the
sampling loss.
Multi-GPU: the same loop runs under DistributedDataParallel when launched by ``torchrun`` (one process
per GPU; the batch size is per process), e.g. ``torchrun --nproc_per_node 8 $(which vtdata) train-wm ...``.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch.nn import functional as F  # noqa: N812
from tqdm import tqdm

from vtwm.checkpoint import load_checkpoint, model_config
from vtwm.data import LatentEpisodes
from vtwm.encoders.base import FrameEncoder
from vtwm.encoders.finetune import TactileFinetuner
from vtwm.model import ConfigError, WMConfig, WorldModel
from vtwm.plan_outcomes import PlanOutcomes, plan_losses
from vtwm.stop_signals import StopSignals, TrainingInterrupted

logger = logging.getLogger(__name__)


@dataclass
class TrainConfig:
    """Training settings.

    Attributes:
        steps: Optimizer steps in all.
        batch_size: Windows per step (per process under DDP).
        lr: Peak learning rate.
        min_lr: Learning rate at the end of the cosine decay.
        warmup: Linear warmup steps (default: min(100, steps // 10)).
        weight_decay: AdamW weight decay.
        betas: AdamW betas.
        horizon: Steps rolled out on the model's own predictions for the sampling loss (paper: 3..5).
        sampling_weight: Weight of the sampling loss relative to teacher forcing (paper: equal).
        val_fraction: Share of episodes held out for validation (split by episode).
        eval_every: Steps between validation passes.
        save_every: Steps between checkpoints (one is also written at the end, and on SIGINT/SIGTERM).
        seed: Seed of initialization, split and batch sampling.
        grad_clip: Gradient norm clip (0: off).
        finetune_tactile: Train the tactile encoder too (needs the cache's tactile frames), reading
            targets from its moving average.
        tactile_lr_scale: The tactile encoder's learning rate relative to the predictor's.
        target_momentum: Momentum of the tactile target encoder's moving average, in [0, 1).
        plan_weight: With planner outcomes (eval-ranking --save-outcomes): weight of the L1 loss of the
            candidates' imagined last frames against the true ones.
        plan_rank_weight: With planner outcomes: weight of the pairwise ranking loss of their goal costs (0:
            off; on the study's data it made the imagined frames worse without ranking better, see the README).
        plan_records: Planner-outcome records (start states) per step.
        plan_candidates: Candidates of each record per step.
    """

    steps: int = 2000
    batch_size: int = 16
    lr: float = 1e-3
    min_lr: float = 1e-5
    warmup: int | None = None
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.95)
    horizon: int = 3
    sampling_weight: float = 1.0
    val_fraction: float = 0.1
    eval_every: int = 200
    save_every: int = 500
    seed: int = 0
    grad_clip: float = 1.0
    finetune_tactile: bool = False
    tactile_lr_scale: float = 0.1
    target_momentum: float = 0.99
    plan_weight: float = 1.0
    plan_rank_weight: float = 0.0
    plan_records: int = 4
    plan_candidates: int = 8

    def __post_init__(self) -> None:
        if min(self.plan_weight, self.plan_rank_weight) < 0 or min(self.plan_records, self.plan_candidates) < 1:
            raise ConfigError(
                f"plan_weight and plan_rank_weight must be >= 0, plan_records and plan_candidates >= 1; got "
                f"{self.plan_weight}, {self.plan_rank_weight}, {self.plan_records}, {self.plan_candidates}"
            )
        if self.steps < 1 or self.batch_size < 1:
            raise ConfigError(f"steps and batch_size must be >= 1, got {self.steps} and {self.batch_size}")
        if self.warmup is None:
            self.warmup = min(100, self.steps // 10)
        if self.save_every < 1 or self.eval_every < 1:
            raise ConfigError(f"save_every and eval_every must be >= 1, got {self.save_every} and {self.eval_every}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"lr must be a finite number > 0, got {self.lr}")
        if not 0 <= self.min_lr <= self.lr:
            raise ConfigError(f"need 0 <= min_lr <= lr, got min_lr={self.min_lr}, lr={self.lr}")
        if not 0 <= self.warmup < self.steps:
            raise ConfigError(f"warmup must be in [0, steps), got {self.warmup}")
        if self.horizon < 0:
            raise ConfigError("horizon must be >= 0 (0 turns the sampling loss off)")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ConfigError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.tactile_lr_scale < 0 or not 0.0 <= self.target_momentum < 1.0:
            raise ConfigError("need tactile_lr_scale >= 0 and target_momentum in [0, 1)")


def _init_distributed() -> tuple[int, int]:
    """(rank, world size): joins the process group when launched by ``torchrun`` with several processes."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if torch.cuda.is_available() else "gloo")
    return dist.get_rank(), dist.get_world_size()


def get_lr(step: int, cfg: TrainConfig) -> float:
    """Learning rate at ``step``: linear warmup to ``lr``, then cosine decay to ``min_lr`` at ``steps``."""
    warmup = int(cfg.warmup or 0)
    if step < warmup:
        return cfg.lr * (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, cfg.steps - warmup))
    return cfg.min_lr + 0.5 * (1.0 + math.cos(math.pi * progress)) * (cfg.lr - cfg.min_lr)


def losses(
    model: torch.nn.Module, batch: dict[str, torch.Tensor], context: int, horizon: int
) -> dict[str, torch.Tensor]:
    """L1 teacher-forcing loss over all next-step predictions and L1 sampling loss, per modality.

    ``batch`` windows hold ``context`` frames: teacher forcing predicts frames 1.. from all of them; the
    sampling loss starts from the first ``context - horizon`` true frames and rolls ``horizon`` steps on.
    Tactile predictions are scored against ``batch["tactile_target"]`` where given (a fine-tuned
    encoder's moving-average latents), else against the inputs.
    """
    vision, actions, tactile = batch["vision"], batch["actions"], batch.get("tactile")
    target = batch.get("tactile_target", tactile)
    if tactile is not None:
        assert target is not None
    out: dict[str, torch.Tensor] = {}
    pv, pt = model(vision[:, :context], actions[:, :context], tactile[:, :context] if tactile is not None else None)
    out["tf_vision"] = F.l1_loss(pv[:, :-1], vision[:, 1:context])  # (B, context-1, Sv, Dv)
    if tactile is not None and target is not None and pt is not None:
        out["tf_tactile"] = F.l1_loss(pt[:, :-1], target[:, 1:context])
    if horizon > 0:
        # roll out from a context of `context - horizon` true frames on the model's own (detached) predictions
        start = context - horizon
        vis, tac = vision[:, :start], tactile[:, :start] if tactile is not None else None
        sv, st = [], []
        for _ in range(horizon):
            n = vis.shape[1]
            qv, qt = model(vis, actions[:, :n], tac)
            sv.append(qv[:, -1])
            vis = torch.cat([vis, qv[:, -1:].detach()], dim=1)
            if tac is not None and qt is not None:
                st.append(qt[:, -1])
                tac = torch.cat([tac, qt[:, -1:].detach()], dim=1)
        out["sample_vision"] = F.l1_loss(torch.stack(sv, 1), vision[:, start : start + horizon])
        if st and target is not None:
            out["sample_tactile"] = F.l1_loss(torch.stack(st, 1), target[:, start : start + horizon])
    return out


class _Objective(torch.nn.Module):
    """The loss terms as one module (the tactile encoder inside when it is fine-tuned), so
    DistributedDataParallel sees a single forward per step."""

    def __init__(
        self, model: WorldModel, context: int, horizon: int, finetuner: TactileFinetuner | None = None
    ) -> None:
        super().__init__()
        self.model, self.context, self.horizon, self.finetuner = model, context, horizon, finetuner

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        if self.finetuner is not None:
            online, target = self.finetuner(batch["tactile_frames"])  # (B, T, St, Dt) each
            batch = {**batch, "tactile": online, "tactile_target": target}
        plans = {k: v for k, v in batch.items() if k.startswith("plan_")}
        out = losses(self.model, {k: v for k, v in batch.items() if k not in plans}, self.context, self.horizon)
        if plans:
            out.update(plan_losses(self.model, plans))
        return out


def total_loss(parts: dict[str, torch.Tensor], cfg: TrainConfig) -> torch.Tensor:
    """Teacher forcing, plus ``sampling_weight`` times the sampling loss and, with planner outcomes, the
    weighted plan losses."""
    tf = sum(v for k, v in parts.items() if k.startswith("tf_"))
    sample = sum(v for k, v in parts.items() if k.startswith("sample_"))
    plan = cfg.plan_weight * parts.get("plan_vision", 0.0) + cfg.plan_rank_weight * parts.get("plan_rank", 0.0)
    return tf + cfg.sampling_weight * sample + plan  # type: ignore[return-value]


class Trainer:
    """Owns model, optimizer, data split and step counter; checkpoints resume exactly.

    Args:
        data: The latent episodes.
        model_config: Predictor settings (its ``use_tactile`` must match the data).
        config: Training settings.
        out: Run folder (checkpoint ``ckpt.pt``, ``log.jsonl``, ``config.json``).
        tactile_encoders: With ``config.finetune_tactile``: the tactile encoder, one object per sensor
            sharing its module (see :class:`TactileFinetuner`); trained from ``data.tactile_frames``.
        meta: Free-form facts kept in the checkpoint and ``config.json`` (e.g. the dataset's path).
        plans: Planner outcomes to train on too (:mod:`vtwm.plan_outcomes`), of the same encoders as ``data``.
    """

    def __init__(
        self,
        data: LatentEpisodes,
        model_config: WMConfig,
        config: TrainConfig,
        out: Path,
        tactile_encoders: Sequence[FrameEncoder] | None = None,
        meta: dict | None = None,
        plans: PlanOutcomes | None = None,
    ) -> None:
        if plans is not None and plans.identity != data.identity:
            raise ConfigError(f"the planner outcomes were encoded by {plans.identity}, the data by {data.identity}")
        if plans is not None and not (config.plan_weight or config.plan_rank_weight):
            raise ConfigError(
                "planner outcomes given, but plan_weight or plan_rank_weight must be > 0 to train on them"
            )
        if plans is not None and model_config.use_tactile and plans.tactile is None:
            raise ConfigError(
                "the planner outcomes hold no tactile latents; a tactile model needs them (or --no-tactile)"
            )
        if model_config.use_tactile and not data.tactile:
            raise ConfigError("the dataset has no tactile latents; train with use_tactile off (--no-tactile)")
        if config.finetune_tactile and not (model_config.use_tactile and data.tactile_frames and tactile_encoders):
            raise ConfigError(
                "finetune_tactile needs a tactile model (not --no-tactile), the cache's tactile frames "
                "(load_cache(..., tactile_frames=True)) and the tactile encoders"
            )
        self.data, self.mcfg, self.cfg, self.out = data, model_config, config, Path(out)
        self.meta = dict(meta or {})
        self.out.mkdir(parents=True, exist_ok=True)
        self.rank, self.world = _init_distributed()
        self.device = torch.device(
            f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}" if torch.cuda.is_available() else "cpu"
        )
        torch.manual_seed(config.seed)  # the same initial weights in every process
        self.model = WorldModel(model_config).to(self.device)
        self.finetuner: TactileFinetuner | None = None
        if config.finetune_tactile:
            pairs = data.tactile_frames[0].ndim == 6  # (T, F, 2, H, W, 3)
            self.finetuner = TactileFinetuner(tactile_encoders or [], config.target_momentum, pairs).to(self.device)
        self.local_objective = _Objective(self.model, model_config.context, config.horizon, self.finetuner)
        self.objective: torch.nn.Module = self.local_objective
        if self.world > 1:  # one DDP forward computes every loss term, then one backward
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.objective = DistributedDataParallel(self.local_objective, device_ids=ids)
        decay = [p for n, p in self.model.named_parameters() if p.dim() >= 2]
        rest = [p for n, p in self.model.named_parameters() if p.dim() < 2]
        groups = [
            {"params": decay, "weight_decay": config.weight_decay, "lr_scale": 1.0},
            {"params": rest, "weight_decay": 0.0, "lr_scale": 1.0},
        ]
        if self.finetuner is not None:
            enc = list(self.finetuner.online.parameters())
            groups.append({"params": enc, "weight_decay": config.weight_decay, "lr_scale": config.tactile_lr_scale})
        self.opt = torch.optim.AdamW(groups, lr=config.lr, betas=config.betas)
        encoder_params = sum(p.numel() for p in self.finetuner.online.parameters()) if self.finetuner else 0
        logger.info(
            "trained parameters: predictor %.2fM, tactile encoder %.2fM",
            self.model.num_params() / 1e6,
            encoder_params / 1e6,
        )
        self.train_eps, self.val_eps = data.split(config.val_fraction, config.seed)
        self.plans = plans
        self.plan_train, self.plan_val = plans.split(config.val_fraction, config.seed) if plans else ([], [])
        self.model.set_normalization(
            {
                k: (m.to(self.device), s.to(self.device))
                for k, (m, s) in data.statistics(self.train_eps, self.mcfg.token_norm).items()
            }
        )
        self.step = 0
        self.window = model_config.context
        if config.horizon >= self.window:
            raise ConfigError(f"horizon ({config.horizon}) must be shorter than the context ({self.window})")

    def _batch(self, episodes: list[int], step: int, salt: int) -> dict[str, torch.Tensor]:
        # a pure function of the step (and of the process under DDP), so resumed runs repeat exactly
        g = torch.Generator().manual_seed(self.cfg.seed * 1_000_003 + step * 7 + salt + 7919 * self.rank)
        batch = self.data.windows(episodes, self.window, self.cfg.batch_size, g)
        plans = self.plan_val if salt else self.plan_train
        if self.plans is not None and plans:
            batch.update(self.plans.batch(plans, self.cfg.plan_records, self.cfg.plan_candidates, g))
        if not self.mcfg.use_tactile:
            batch.pop("tactile", None)
            batch.pop("plan_tactile", None)
        if self.finetuner is None:
            batch.pop("tactile_frames", None)
        return {k: v.to(self.device) for k, v in batch.items()}

    def train_step(self) -> dict[str, float]:
        """One optimizer step; returns the losses (before the step) by name."""
        lr = get_lr(self.step, self.cfg)
        for group in self.opt.param_groups:
            group["lr"] = lr * group.get("lr_scale", 1.0)
        self.objective.train()
        parts = self.objective(self._batch(self.train_eps, self.step, 0))
        loss = total_loss(parts, self.cfg)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.grad_clip > 0:
            params = [p for g in self.opt.param_groups for p in g["params"]]
            torch.nn.utils.clip_grad_norm_(params, self.cfg.grad_clip)
        self.opt.step()
        if self.finetuner is not None:
            self.finetuner.update_target()
        self.step += 1
        return {
            "step": self.step,
            "lr": lr,
            "loss": float(loss.detach()),
            **{k: float(v.detach()) for k, v in parts.items()},
        }

    @torch.no_grad()
    def validate(self, batches: int = 4) -> dict[str, float]:
        """Mean validation losses per modality over a fixed set of windows."""
        if not self.val_eps:
            return {}
        self.local_objective.eval()  # not through DDP: no gradients to reduce
        sums: dict[str, float] = {}
        for i in range(batches):
            parts = self.local_objective(self._batch(self.val_eps, i, 1))
            for k, v in parts.items():
                sums[f"val_{k}"] = sums.get(f"val_{k}", 0.0) + float(v) / batches
        return sums

    def save(self) -> Path:
        path = self.out / "ckpt.pt"
        if self.rank != 0:  # one writer under DDP
            return path
        tmp = path.with_suffix(".tmp")
        torch.save(
            {
                "model": self.model.state_dict(),
                "optimizer": self.opt.state_dict(),
                "step": self.step,
                "model_config": asdict(self.mcfg),
                "train_config": asdict(self.cfg),
                "encoder_identity": self.data.identity,
                "tactile_encoder": self.finetuner.state_dict() if self.finetuner is not None else None,
                "meta": self.meta,
            },
            tmp,
        )
        os.replace(tmp, path)  # a crash mid-save leaves the previous checkpoint
        return path

    def load(self, path: Path) -> None:
        ckpt = load_checkpoint(path, self.device)
        if asdict(WMConfig(**model_config(ckpt))) != asdict(self.mcfg):  # settings newer than it at their defaults
            raise ConfigError(f"checkpoint {path} was trained with another model config: {ckpt['model_config']}")
        if ckpt["encoder_identity"] != self.data.identity:
            raise ConfigError(
                f"checkpoint {path} was trained on latents of {ckpt['encoder_identity']!r}, "
                f"the dataset has {self.data.identity!r}"
            )
        self.model.load_state_dict(ckpt["model"])
        if (ckpt.get("tactile_encoder") is not None) != (self.finetuner is not None):
            raise ConfigError(
                f"checkpoint {path} and this run differ in finetune_tactile; resume with the same setting"
            )
        if self.finetuner is not None:
            self.finetuner.load_state_dict(ckpt["tactile_encoder"])
        self.opt.load_state_dict(ckpt["optimizer"])
        self.step = int(ckpt["step"])

    def initialize_from(self, path: Path) -> None:
        """Start from another run's trained weights and input statistics (fresh optimizer and schedule)."""
        ckpt = load_checkpoint(path, self.device)
        if asdict(WMConfig(**model_config(ckpt))) != asdict(self.mcfg):  # settings newer than it at their defaults
            raise ConfigError(f"{path} was trained with another model config: {ckpt['model_config']}")
        if ckpt["encoder_identity"] != self.data.identity:
            raise ConfigError(f"{path} was trained on latents of other encoders ({ckpt['encoder_identity']!r})")
        self.model.load_state_dict(ckpt["model"])
        self.meta["initialized_from"] = str(path)

    def fit(self, progress: bool = True, stop_at: int | None = None) -> list[dict[str, float]]:
        """Train up to ``config.steps`` (or pause at ``stop_at``, checkpointed), logging to ``log.jsonl``.

        SIGINT and SIGTERM end the step under way, write a checkpoint and raise
        :class:`TrainingInterrupted`, so at most one step is lost. Log rows past the checkpoint a
        crash left behind are dropped before training goes on, so the log matches the run.

        Returns the log rows of this call.
        """
        end = self.cfg.steps if stop_at is None else min(stop_at, self.cfg.steps)
        if self.rank != 0:
            progress = False
        if self.rank == 0:
            config = {
                "model": asdict(self.mcfg),
                "train": asdict(self.cfg),
                "encoder": self.data.identity,
                "meta": self.meta,
            }
            (self.out / "config.json").write_text(json.dumps(config, indent=2))
            self._trim_log()
        rows = []
        bar = tqdm(total=self.cfg.steps, initial=self.step, desc="train-wm", disable=not progress)
        with StopSignals() as stop, open(self.out / "log.jsonl", "a") as log:
            while self.step < end and not stop.received:
                row = self.train_step()
                if self.step % self.cfg.eval_every == 0 or self.step == self.cfg.steps:
                    row.update(self.validate())
                rows.append(row)
                if self.rank == 0:
                    log.write(json.dumps(row) + "\n")
                bar.update(1)
                bar.set_postfix(loss=f"{row['loss']:.4f}")
                if self.step % self.cfg.save_every == 0 or self.step == end:
                    self.save()
            if stop.received and self.step < end:
                self.save()
                log.flush()
                bar.close()
                raise TrainingInterrupted(self.step, self.out / "ckpt.pt", stop.received[0])
        bar.close()
        return rows

    def _trim_log(self) -> None:
        path = self.out / "log.jsonl"
        if not path.is_file():
            return
        lines = path.read_text().splitlines()
        keep = []
        for line in lines:
            try:
                if int(json.loads(line)["step"]) <= self.step:
                    keep.append(line)
            except (ValueError, KeyError, TypeError):
                continue
        if len(keep) != len(lines):
            path.write_text("".join(k + "\n" for k in keep))
